# A narrower MC-CNN fast tower for the presets' features: the wheel's tower (5 convolutions of 64 channels,
# Middlebury weights) distilled into one whose first four convolutions have 32 channels and whose 64 feature
# channels stay, so that every volume and the LRCR (which takes the features as its context) run on it as they
# are (lrcr_ros/train/distil.py). About a third of the wide tower's multiply-adds. Trained on crops of the
# images of the same 12 realdev pairs that train default's working-resolution LRCR, at random working scales
# 0.3-1.0, mirrored and upside down; no ground truth is used. The other five pairs' images choose best.pt (the
# validation similarity error at scale 0.5). Resumes from runs/distil_h32/resume.pt; scripts/train_distil.sh
# trains and ships it as lrcr_ros/weights/mccnn_fast_h32.pt.
stage: distil_tower
preset: default
name: distil_tower_h32
output: runs/distil_h32
iterations: 3000
batch_size: 4
crop_rows: 40
optimizer: adam
lr: 0.0003
grad_clip: 5.0
seed: 0
threads: 2
val_every_iterations: 250
distil: {hidden_channels: 32, crop_width: 224, levels: 64, scales: [0.3, 1.0], temperature: 0.05,
         feature_weight: 1.0, similarity_weight: 10.0, kl_weight: 0.1, val_scale: 0.5, max_lr: 0.001}
validation_pairs:
  root: ../shared/realdev
  names: [kitti2012_000000, mb2001_tsukuba, mb2006_cloth3_half, middeval3_teddyH, sceneflow_ft3d_dmbdemo_0]
data:
  real_pairs:
    root: ../shared/realdev
    names: [aloe_opencv, kitti2015_000046, mb2001_venus, mb2003_teddy_quarter, mb2005_art_full, mb2005_dolls_full,
            mb2005_reindeer_half, mb2006_wood2_half, sceneflow_ft3d_A0032_0006, sceneflow_ft3d_TRAIN_A_0000_0006,
            sceneflow_ft3d_TRAIN_B_0749_0015, sceneflow_ft3d_dmbdemo_4]
