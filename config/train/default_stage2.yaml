# Stage 2 of the shipped default: from stage 1's weights, T = 5, L1 at every step for both views, later steps
# weighted more (step_gamma 0.8) and the loss on pixels visible in the other view (noc). Successive updates
# (accumulate: each step adds to the previous step's cost tensor), each later update gated per pixel by the last
# step's learned error map (attention_gate), and the comparative branch starting as a left-right check
# (comparative_init: consistency) that training then changes. README, "Training".
stage: lrcr_stage2
preset: lrcr_cpu
lrcr: {accumulate: true, attention_gate: true, comparative_init: consistency}
name: default
output: runs/default/stage2_full
init_from: runs/default/stage1/last.pt
variant: full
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
