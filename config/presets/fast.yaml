# The latency preset: the coarse-to-fine LRCR (T = 2) of default's weights file over MC-CNN + SGM costs at 0.45 of
# the input resolution, the LRCR on that volume pooled by 4 (min_pool 4: 1/8.9 of the input for range 128), any
# range 16..512, then a full-resolution sub-pixel step (ZNCC within +-2 px of the upsampled disparity, 7x7
# windows, no SGM over the offsets: lrcr_ros/model/full_res_step.py) and default's weighted median at depth edges
# (radius 7, inherited). The scale, the steps and the full-resolution step were chosen on the 17 realdev pairs
# under the 0.3 s budget at 640x480 (docs/research.md, "2026-12-22 (12)": until then fast ran at 3/8 with T = 5
# and the step at +-4 px with SGM). The working-resolution LRCR does not fit the budget: off.
extends: default
name: fast
description: "fast: the coarse-to-fine LRCR (default's weights file, T = 2) over 0.45-resolution costs, with a full-resolution sub-pixel step"
scale: 0.45
coarse_lrcr: {levels: 32, min_pool: 4}
# two of the weights' five steps: at 0.45 the steps after the second change realdev by under 0.1 % (8.21 at T = 5,
# 8.22 at T = 2, with the full-resolution step) and each costs about 18 ms at 640x480
lrcr: {steps: 2}
# the full-resolution step without its SGM (p2 0) costs about 19 ms at 640x480, with it 45 ms: radius 2 and a 7x7
# window chosen among radius 1-3 and windows 2-5 (realdev 8.25 without the step, 8.15 with it; Motorcycle bad-1
# 19.4 -> 16.1 %)
postprocess: {full_res_step: true, full_res_radius: 2, full_res_window: 3, full_res_p1: 0.0, full_res_p2: 0.0}
fine_lrcr: null
# small_images (default's, inherited): images with fewer pixels than 640x480 at a larger scale, up to full
# resolution, the working pixels of a 640x480 image at 0.45
