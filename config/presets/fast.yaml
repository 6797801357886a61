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
# no weighted median at depth edges (default's): radius 3 would buy 1.3 % on realdev for 15 ms at 640x480, radius 7
# 3.5 % for 69 ms, and the budget is 0.3 s (research.md, "2026-12-22 (9)"); postprocess.weighted_median turns it on
postprocess: {full_res_step: true, full_res_radius: 4, full_res_window: 4, full_res_p1: 0.4, full_res_p2: 4.0,
              weighted_median: false}
fine_lrcr: null
# small_images (default's, inherited): images with fewer pixels than 640x480 at a larger scale, up to full
# resolution, the working pixels of a 640x480 image at 3/8
