# An ablation of default's working-resolution LRCR (the paper's Table 1; the variants of
# lrcr_ros/model/fine_lrcr.py): no comparison of the views: no error map, no left-right difference among the inputs.
# Everything else is default's. Trained by scripts/train_fine_ablations.sh with config/train/default_fine_wo_comp.yaml
# (default's training config with this preset: the same pairs, iterations, seed and checkpoint choice).
extends: default
name: default_wo_comp
description: "default with its working-resolution LRCR's wo_comp ablation"
fine_lrcr: {channels: 8, steps: 4, downsample: 2, variant: wo_comp, weights: fine_lrcr_wo_comp.pt}
