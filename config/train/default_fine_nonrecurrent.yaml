# The nonrecurrent ablation of default's working-resolution LRCR (config/presets/default_nonrecurrent.yaml): default's own
# training config (default_fine.yaml: the same 12 realdev pairs, 1500 iterations, seed 0, the checkpoint chosen
# on the same five pairs) with the ablated preset, one step; scripts/train_fine_ablations.sh trains and ships it.
stage: fine_lrcr
preset: default_nonrecurrent
name: default_fine_nonrecurrent
output: runs/default/fine_nonrecurrent
steps: 1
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
