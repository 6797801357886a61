# The shipped default: the coarse-to-fine LRCR of lrcr_coarse.yaml with the weights of scripts/train_coarse.sh.
# Any max_disparity from 16 to 256 with the same weights (README: accuracy on real pairs, latency).
extends: lrcr_coarse
name: default
description: "default: coarse-to-fine LRCR (T = 5) over half-resolution MC-CNN + SGM costs, any range 16..256; trained on synthetic data"
weights: coarse.pt
