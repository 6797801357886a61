# The latency preset: the coarse-to-fine LRCR (T = 2) of default's weights file over costs at half the input
# resolution from a narrow MC-CNN tower (lrcr_ros/weights/mccnn_fast_h32.pt: the wheel's MC-CNN fast distilled to
# 32 channels in its first four convolutions, 64 features as before, about 0.55x its time here; trained by
# lrcr_ros/train/distil.py on the images of the 12 realdev training pairs, no ground truth) + SGM, the LRCR on that
# volume pooled by 4 (min_pool 4: 1/8 of the input for range 128), any range 16..512, then a full-resolution
# sub-pixel step (ZNCC within +-2 px of the upsampled disparity, 7x7 windows, SGM over the five offsets:
# lrcr_ros/model/full_res_step.py) and default's weighted median at depth edges (radius 7, inherited). The tower,
# the scale and the step were chosen on the 17 realdev pairs under the 0.3 s budget at 640x480 (docs/research.md,
# "2026-12-22 (15)"; until then fast ran the wheel's tower at 0.45 with the step without SGM, now
# config/examples/fast_mccnn.yaml). The working-resolution LRCR does not fit the budget: off.
extends: default
name: fast
description: "fast: the coarse-to-fine LRCR (default's weights file, T = 2) over half-resolution costs of a distilled MC-CNN tower, with a full-resolution sub-pixel step"
scale: 0.5
cost_network: {hidden_channels: 32, weights: mccnn_fast_h32.pt}
coarse_lrcr: {levels: 32, min_pool: 4}
# two of the weights' five steps: the steps after the second change realdev by under 0.1 % (docs/research.md,
# "2026-12-22 (12)") and each costs about 18 ms at 640x480
lrcr: {steps: 2}
# radius 2 and a 7x7 window chosen among radius 1-3 and windows 2-5 at 0.45 ("(12)"); the SGM over the offsets
# (P1 0.4, P2 4) since the distilled tower made room for it ("(14)", "(15)")
postprocess: {full_res_step: true, full_res_radius: 2, full_res_window: 3, full_res_p1: 0.4, full_res_p2: 4.0}
fine_lrcr: null
# small_images (default's, inherited): images with fewer pixels than 640x480 at a larger scale, up to full
# resolution, the working pixels of a 640x480 image at 0.5
