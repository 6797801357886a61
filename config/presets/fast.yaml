# The latency preset: default's coarse-to-fine LRCR and weights over quarter-resolution MC-CNN + SGM costs (the
# LRCR at 1/8 resolution for range 128), any range 16..256, then the full-resolution sub-pixel step (ZNCC within
# +-4 px of the upsampled disparity, the offsets' costs aggregated by SGM: lrcr_ros/model/full_res_step.py). The step's radius and window were chosen on
# the 17 realdev pairs (docs/research.md); on default's half-resolution output it does not help and is off.
extends: default
name: fast
description: "fast: the default's coarse-to-fine LRCR (same weights) over quarter-resolution costs, with a full-resolution sub-pixel step"
scale: 0.25
postprocess: {full_res_step: true, full_res_radius: 4, full_res_window: 4, full_res_p1: 0.4, full_res_p2: 4.0}
