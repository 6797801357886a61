# The working-resolution LRCR of the shipped default (fine_lrcr in config/presets/default.yaml): two stacked
# ConvLSTMs of 8 channels and a comparative branch, refining both views for 4 steps after the coarse chain's
# read-out and left-right fill (lrcr_ros/model/fine_lrcr.py). Trained from scratch on 48-row strips of the same
# 12 real pairs of shared/realdev that train the coarse LRCR's stage 2 (left ground truth at the working
# resolution, smooth L1 truncated at 8 px, later steps weighted more); every 250 iterations the other five pairs
# are scored and the best so far is kept as best.pt, which is what ships: all 17 pairs are in-sample for it
# (README). 1500 iterations: at this learning rate a longer run overfits the twelve pairs (a 2500-iteration
# run peaked at 1000 and was worse than no refinement from 2000 on; docs/research.md). Augmented strips and
# 24 generated pairs beside the real ones did not help (same page). Resumes from runs/default/fine/resume.pt;
# scripts/train_fine.sh trains and ships it.
stage: fine_lrcr
preset: default
name: default_fine
output: runs/default/fine
steps: 4
iterations: 1500
crop_rows: 48
optimizer: adam
lr: 0.0003
grad_clip: 5.0
l1_cap: 8.0
step_gamma: 0.8
seed: 0
threads: 2
val_every_iterations: 250
validation_pairs:
  root: ../shared/realdev
  names: [kitti2012_000000, mb2001_tsukuba, mb2006_cloth3_half, middeval3_teddyH, sceneflow_ft3d_dmbdemo_0]
data:
  real_pairs:
    root: ../shared/realdev
    names: [aloe_opencv, kitti2015_000046, mb2001_venus, mb2003_teddy_quarter, mb2005_art_full, mb2005_dolls_full,
            mb2005_reindeer_half, mb2006_wood2_half, sceneflow_ft3d_A0032_0006, sceneflow_ft3d_TRAIN_A_0000_0006,
            sceneflow_ft3d_TRAIN_B_0749_0015, sceneflow_ft3d_dmbdemo_4]
