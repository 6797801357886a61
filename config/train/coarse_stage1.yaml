# Stage 1 of the shipped coarse-to-fine default (default / fast): the non-recurrent LRCR (T = 1, H = C = 0) on
# pooled volumes of synthetic pairs at range 128. Reproduce lrcr_ros/weights/coarse.pt with: bash scripts/train_coarse.sh
stage: lrcr_stage1
preset: lrcr_coarse
name: coarse_stage1
output: runs/coarse/stage1
steps: 1
epochs: 4
batch_size: 4
optimizer: adam
peak_loss_weight: 1.0
grad_clip: 5.0
lr: 0.002
seed: 0
threads: 1
real_validation: false
# 256x512 pairs: the LRCR sees them pooled to 64x128 (half resolution, then by 2), disparities up to 128 px
data: {train_samples: 256, val_samples: 16, height: 256, width: 512, seed: 301, synthetic: {photo_texture_fraction: 1.0}}
