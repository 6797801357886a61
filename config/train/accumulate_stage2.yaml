# A probe, not shipped (README, "Stage-2 probes"): config/train/default_stage2.yaml without the attention gate
# and with the comparative branch initialised at random: successive updates (accumulate: each step adds to the
# previous step's cost tensor), later steps weighted more (step_gamma 0.8, as RAFT's), the loss on pixels visible
# in the other view only (noc).
#   python -m lrcr_ros train --config config/train/accumulate_stage2.yaml
stage: lrcr_stage2
preset: lrcr_cpu
lrcr: {accumulate: true}
name: accumulate
output: runs/probe/accumulate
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
data: {train_samples: 160, val_samples: 16, height: 128, width: 256, seed: 202, synthetic: {photo_texture_fraction: 1.0}}
