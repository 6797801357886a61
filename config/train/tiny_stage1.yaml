# Train a tiny LRCR from scratch in about a minute on a laptop CPU (stage 1: non-recurrent, T = 1):
#   python -m lrcr_ros train --config config/train/tiny_stage1.yaml
# then stage 2 (T = 3, comparative branch on):
#   python -m lrcr_ros train --config config/train/tiny_stage2.yaml
stage: lrcr_stage1
preset: lrcr_tiny
name: tiny_stage1
output: runs/tiny_stage1
steps: 1
epochs: 2
batch_size: 4
lr: 0.002
seed: 0
real_validation: false
data: {train_samples: 32, val_samples: 4, height: 96, width: 160, seed: 11}
