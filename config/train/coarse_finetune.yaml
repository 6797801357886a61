# NOT SHIPPED (a probe of 2026-12-17, docs/research.md): stage 2 continued at the shipped default's working
# resolution, the default preset itself (scale 0.75, so the LRCR sees the volume pooled by 4, which the stage-2
# weights, trained at scale 0.5 and pooled by 2, never saw; there the five steps make realdev 2.6 % worse than
# --steps 0). From the shipped weights, at a lower learning rate, with stage 2's data, loss and validation
# (synthetic pairs and crops of 12 realdev pairs; the other five scored through the whole pipeline every 100
# iterations, the best kept as best.pt). 500 iterations on this CPU made the validation pairs worse (3.57-3.95
# against 3.49 before and 3.49 at --steps 0), so it was stopped; coarse.pt stays the stage-2 checkpoint.
#   .venv/bin/python -m lrcr_ros train --config config/train/coarse_finetune.yaml
stage: lrcr_stage2
preset: default
name: default
output: runs/coarse/finetune
init_from: lrcr_ros/weights/coarse.pt
variant: full
steps: 5
epochs: 60
batch_size: 4
optimizer: adam
peak_loss_weight: 1.0
grad_clip: 5.0
lr: 0.0002
step_gamma: 0.8
loss_pixels: noc
seed: 1
threads: 2
real_validation: false
val_every_iterations: 100
validation_pairs:
  root: ../shared/realdev
  names: [kitti2012_000000, mb2001_tsukuba, mb2006_cloth3_half, middeval3_teddyH, sceneflow_ft3d_dmbdemo_0]
data:
  train_samples: 192
  val_samples: 16
  height: 256
  width: 512
  seed: 402
  refresh_every: 2
  synthetic: {photo_texture_fraction: 1.0}
  real_pairs:
    root: ../shared/realdev
    names: [aloe_opencv, kitti2015_000046, mb2001_venus, mb2003_teddy_quarter, mb2005_art_full, mb2005_dolls_full,
            mb2005_reindeer_half, mb2006_wood2_half, sceneflow_ft3d_A0032_0006, sceneflow_ft3d_TRAIN_A_0000_0006,
            sceneflow_ft3d_TRAIN_B_0749_0015, sceneflow_ft3d_dmbdemo_4]
    repeats: 8
