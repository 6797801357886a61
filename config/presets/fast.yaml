# The latency preset: the coarse-to-fine LRCR (T = 2) of default's weights file over MC-CNN + SGM costs at 0.45 of
# the input resolution, the LRCR on that volume pooled by 4 (min_pool 4: 1/8.9 of the input for range 128), any
# range 16..512, then default's weighted median at depth edges (radius 7, inherited). The scale, the steps and
# the full-resolution sub-pixel step (off here; lrcr_ros/model/full_res_step.py) were chosen on the 17 realdev
# pairs under the 0.3 s budget at 640x480 (docs/research.md, "2026-12-22 (12)": until then fast ran at 3/8 with
# T = 5 and the step). The working-resolution LRCR does not fit the budget: off.
extends: default
name: fast
description: "fast: the coarse-to-fine LRCR (default's weights file, T = 2) over 0.45-resolution costs"
scale: 0.45
coarse_lrcr: {levels: 32, min_pool: 4}
# two of the weights' five steps: at 0.45 the steps after the second change realdev by under 0.1 % (8.21 at T = 5,
# 8.22 at T = 2, with the full-resolution step) and each costs about 18 ms at 640x480
lrcr: {steps: 2}
# the full-resolution step stays tuned (radius 4, window 4, SGM penalties) for a user who switches it on, live:
# at 0.45 it costs about 45 ms and buys 0.4 % on realdev (8.22 against 8.25)
postprocess: {full_res_step: false, full_res_radius: 4, full_res_window: 4, full_res_p1: 0.4, full_res_p2: 4.0}
fine_lrcr: null
# small_images (default's, inherited): images with fewer pixels than 640x480 at a larger scale, up to full
# resolution, the working pixels of a 640x480 image at 0.45
