# Stage 1 of the shipped models: the non-recurrent LRCR (T = 1, H = C = 0) on synthetic pairs.
# Reproduce everything shipped in lrcr_ros/weights/ with: bash scripts/train_default.sh
stage: lrcr_stage1
preset: lrcr_cpu
name: stage1
output: runs/default/stage1
steps: 1
epochs: 3
batch_size: 4
optimizer: adam
peak_loss_weight: 1.0
grad_clip: 5.0
lr: 0.002
seed: 0
threads: 2
real_validation: true
data: {train_samples: 256, val_samples: 16, height: 128, width: 256, seed: 101}
