# A probe, not shipped (README, "Stage-2 probes"): config/train/accumulate_stage2.yaml with each later step's
# update gated by the last step's error map (attention_gate) and the comparative branch starting as a
# left-right check (comparative_init: consistency) that training then changes. Its ablations, same budget:
#   --set variant=wo_atten (the hand-made map as the gate), --set variant=wo_comp (no map: ungated),
#   --set variant=nonrecurrent --set steps=1
#   python -m lrcr_ros train --config config/train/gated_stage2.yaml
stage: lrcr_stage2
preset: lrcr_cpu
lrcr: {accumulate: true, attention_gate: true, comparative_init: consistency}
name: gated
output: runs/probe/gated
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
