# Stage 2 of the shipped coarse-to-fine default: from stage 1, T = 5, L1 + peak loss at every step for both views
# (later steps weighted more, step_gamma 0.8; loss on pixels visible in the other view), the same local read-out
# in training as at inference (train_regression: local). The training set: synthetic pairs (new ones every 2
# epochs) and random crops of 12 real pairs of shared/realdev (each 8 times; left ground truth only). Every 150
# iterations the full pipeline is scored on the other five real pairs of shared/realdev and the best so far is
# kept as best.pt, which is what ships: all 17 pairs are in-sample for the shipped weights (README). Resumes
# from runs/coarse/stage2/resume.pt.
stage: lrcr_stage2
preset: lrcr_coarse
name: default
output: runs/coarse/stage2
init_from: runs/coarse/stage1/last.pt
variant: full
steps: 5
epochs: 200
batch_size: 4
optimizer: adam
peak_loss_weight: 1.0
grad_clip: 5.0
lr: 0.0005
step_gamma: 0.8
loss_pixels: noc
seed: 0
threads: 2
real_validation: false
val_every_iterations: 150
validation_pairs:
  root: ../shared/realdev
  names: [kitti2012_000000, mb2001_tsukuba, mb2006_cloth3_half, middeval3_teddyH, sceneflow_ft3d_dmbdemo_0]
data:
  train_samples: 192
  val_samples: 16
  height: 256
  width: 512
  seed: 401
  refresh_every: 2
  synthetic: {photo_texture_fraction: 1.0}
  real_pairs:
    root: ../shared/realdev
    names: [aloe_opencv, kitti2015_000046, mb2001_venus, mb2003_teddy_quarter, mb2005_art_full, mb2005_dolls_full,
            mb2005_reindeer_half, mb2006_wood2_half, sceneflow_ft3d_A0032_0006, sceneflow_ft3d_TRAIN_A_0000_0006,
            sceneflow_ft3d_TRAIN_B_0749_0015, sceneflow_ft3d_dmbdemo_4]
    repeats: 8
