# An ablation of default's working-resolution LRCR (the paper's Table 1; the variants of
# lrcr_ros/model/fine_lrcr.py): the hand-made map 1 - exp(-|D - D'|) in place of the learned error map (no comparative branch).
# Everything else is default's. Trained by scripts/train_fine_ablations.sh with config/train/default_fine_wo_atten.yaml
# (default's training config with this preset: the same pairs, iterations, seed and checkpoint choice).
extends: default
name: default_wo_atten
description: "default with its working-resolution LRCR's wo_atten ablation"
fine_lrcr: {channels: 8, steps: 4, downsample: 2, variant: wo_atten, weights: fine_lrcr_wo_atten.pt}
