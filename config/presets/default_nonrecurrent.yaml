# An ablation of default's working-resolution LRCR (the paper's Table 1; the variants of
# lrcr_ros/model/fine_lrcr.py): one step, no recurrence (its published map is the hand-made one).
# Everything else is default's. Trained by scripts/train_fine_ablations.sh with config/train/default_fine_nonrecurrent.yaml
# (default's training config with this preset: the same pairs, iterations, seed and checkpoint choice).
extends: default
name: default_nonrecurrent
description: "default with its working-resolution LRCR's nonrecurrent ablation"
fine_lrcr: {channels: 8, steps: 1, downsample: 2, variant: nonrecurrent, weights: fine_lrcr_nonrecurrent.pt}
