# The shipped default: the coarse-to-fine LRCR of lrcr_coarse.yaml with the weights of scripts/train_coarse.sh,
# run at three-quarter resolution (lrcr_coarse trains at half): MC-CNN fast + SGM with range x 0.75 levels, the
# LRCR on that volume pooled by 3 (1/4 of the input for range 128). Any max_disparity from 16 to 256 with the
# same weights (README: accuracy on real pairs, latency). The scale was chosen on the 17 realdev pairs among
# 0.5, 0.625 and 0.75 with the 1.5 s budget at 640x480 (docs/research.md).
extends: lrcr_coarse
name: default
description: "default: coarse-to-fine LRCR (T = 5) over three-quarter-resolution MC-CNN + SGM costs, any range 16..256; trained on synthetic and real pairs"
scale: 0.75
weights: coarse.pt
# the pooling factor any whole number (96 levels at range 128 pooled by 3, not 4): the LRCR then runs at 1/4 of
# the input with all 32 levels for range 128, the geometry stage 2 trained at (half resolution pooled by 2).
# Realdev 6.26 -> 6.19 (steps 0: 6.11 -> 6.06), held-out Motorcycle bad-2 8.57 -> 8.55 % (docs/research.md)
coarse_lrcr: {factors: integers}
# the LRCR's attention as a second fill mask: pixels whose learned error map exceeds 0.5 are refilled with those
# failing the left-right check (0.5 chosen on realdev among 0.3-0.9 at half resolution; README, research.md)
postprocess: {attention_fill: 0.5}
