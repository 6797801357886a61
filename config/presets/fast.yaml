# The latency preset: the coarse-to-fine LRCR (T = 5) of default's weights file over MC-CNN + SGM costs at 3/8 of the input
# resolution, the LRCR on that volume pooled by 4 (min_pool 4: 1/10.7 of the input for range 128), any range
# 16..512, then the full-resolution sub-pixel step (ZNCC within +-4 px of the upsampled disparity, the offsets'
# costs aggregated by SGM: lrcr_ros/model/full_res_step.py). The scale and pooling were chosen on the 17 realdev
# pairs under the 0.3 s budget at 640x480, the step's radius and window too (docs/research.md); on default's
# output the step does not help and is off. The working-resolution LRCR does not fit the budget: off.
extends: default
name: fast
description: "fast: the coarse-to-fine LRCR (default's weights file) over 3/8-resolution costs, with a full-resolution sub-pixel step"
scale: 0.375
coarse_lrcr: {levels: 32, min_pool: 4}
# default's weighted median at depth edges (radius 7, inherited) ends the chain: -3.5 % on realdev for about 30 ms
# at 640x480 (research.md, "2026-12-22 (10)")
postprocess: {full_res_step: true, full_res_radius: 4, full_res_window: 4, full_res_p1: 0.4, full_res_p2: 4.0}
fine_lrcr: null
# small_images (default's, inherited): images with fewer pixels than 640x480 at a larger scale, up to full
# resolution, the working pixels of a 640x480 image at 3/8
