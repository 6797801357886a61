# The latency preset: default's coarse-to-fine LRCR and weights over quarter-resolution MC-CNN + SGM costs (the
# LRCR at 1/8 resolution for range 128), any range 16..256.
extends: default
name: fast
description: "fast: the default's coarse-to-fine LRCR (same weights) over quarter-resolution costs"
scale: 0.25
