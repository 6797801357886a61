# The shipped default: MC-CNN fast + SGM at three-quarter resolution (range x 0.75 levels); the volume pooled by 4
# (1/5.3 of the input for range 128) and its winners read out near the working volume's best costs (the chain
# of lrcr_coarse.yaml, whose coarse LRCR the default does not run: on realdev it made the read-out 2.5 % worse);
# the left-right fill; then the working-resolution LRCR (fine_lrcr: two stacked ConvLSTMs and a comparative
# branch, both views, T = 4) with the weights of scripts/train_fine.sh. Any max_disparity from 16 to 512 with
# the same weights (README: accuracy on real pairs, latency). The scale was chosen on the 17 realdev pairs
# among 0.5, 0.625 and 0.75 with the 1.5 s budget at 640x480 (docs/research.md).
extends: lrcr_coarse
name: default
# (the description is the one the shipped checkpoints embed; ranges 257..512 run too)
description: "default: working-resolution LRCR (T = 4) over the coarse-to-fine read-out of three-quarter-resolution MC-CNN + SGM costs, any range 16..256; trained on real pairs"
scale: 0.75
# images with fewer pixels than 640x480 run at a larger scale, up to full resolution: the working pixels of a
# 640x480 image at 3/4 (so no smaller image takes longer than 640x480 does), spent on resolution (README)
small_images: {max_scale: 1.0, reference_size: [640, 480]}
weights: coarse.pt
# the LRCR's attention as a second fill mask: pixels whose learned error map exceeds 0.5 are refilled with those
# failing the left-right check (0.5 chosen on realdev among 0.3-0.9 at half resolution; README, research.md);
# at the input resolution, an image-guided weighted median of radius 7 at depth edges only (the pixels whose 3x3
# disparity range exceeds 1 px): it moves the 3/4-resolution disparity edges onto the image's (chosen on realdev
# among radius 3-13, edge threshold 0.5-2, intensity sigma 0.03-0.1; research.md, "2026-12-22 (9)")
postprocess: {attention_fill: 0.5, weighted_median: true, weighted_median_edge: 1.0, weighted_median_radius: 7,
              weighted_median_sigma_intensity: 0.05, weighted_median_sigma_space: 7.0}
fine_lrcr: {channels: 8, steps: 4, downsample: 2, weights: fine_lrcr.pt}
