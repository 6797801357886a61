# The shipped default: the coarse-to-fine LRCR of lrcr_coarse.yaml with the weights of scripts/train_coarse.sh,
# run at three-quarter resolution (lrcr_coarse trains at half): MC-CNN fast + SGM with range x 0.75 levels, the
# LRCR on that volume pooled by 4 (1/5.3 of the input for range 128). Any max_disparity from 16 to 256 with the
# same weights (README: accuracy on real pairs, latency). The scale was chosen on the 17 realdev pairs among
# 0.5, 0.625 and 0.75 with the 1.5 s budget at 640x480 (docs/research.md).
extends: lrcr_coarse
name: default
description: "default: coarse-to-fine LRCR (T = 5) over three-quarter-resolution MC-CNN + SGM costs, any range 16..256; trained on synthetic and real pairs"
scale: 0.75
weights: coarse.pt
# the LRCR's attention as a second fill mask: pixels whose learned error map exceeds 0.5 are refilled with those
# failing the left-right check (0.5 chosen on realdev among 0.3-0.9 at half resolution; README, research.md)
postprocess: {attention_fill: 0.5}
