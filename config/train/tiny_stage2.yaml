# Stage 2 of the tiny model: starts from stage 1's weights, T = 3 (see tiny_stage1.yaml)
stage: lrcr_stage2
preset: lrcr_tiny
name: tiny_stage2
output: runs/tiny_stage2
init_from: runs/tiny_stage1/last.pt
steps: 3
epochs: 2
batch_size: 4
lr: 0.001
seed: 0
real_validation: false
data: {train_samples: 32, val_samples: 4, height: 96, width: 160, seed: 12}
