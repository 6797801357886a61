# Stage 2 of the "w/o atten" ablation: as default_stage2.yaml with the learned error map replaced by the
# hand-made 1 - exp(-|D - D'|) map (which then gates the updates; no comparative branch to initialise).
stage: lrcr_stage2
preset: lrcr_cpu
lrcr: {accumulate: true, attention_gate: true}
name: lrcr_wo_atten
output: runs/default/stage2_wo_atten
init_from: runs/default/stage1/last.pt
variant: wo_atten
steps: 5
epochs: 1
batch_size: 2
optimizer: adam
peak_loss_weight: 1.0
grad_clip: 5.0
lr: 0.0005
step_gamma: 0.8
loss_pixels: noc
seed: 0
threads: 2
real_validation: true
# photographs only as textures (with procedural ones 23-29 % of the visible pixels of shapes scenes are wrong
# in the input volume, with photographs 8 %: scripts/synthetic_input_errors.py), and
# 128x256 crops (fewer pixels without a match at the left border than 96x192)
data: {train_samples: 160, val_samples: 16, height: 128, width: 256, seed: 202, synthetic: {photo_texture_fraction: 1.0}}
