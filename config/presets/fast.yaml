# The latency preset: default's coarse-to-fine LRCR and weights over quarter-resolution MC-CNN + SGM costs (the
# LRCR at 1/8 resolution), any range 16..256; about 0.2 s per 640x480 pair here (README).
name: fast
description: "fast: the default's coarse-to-fine LRCR (same weights) over quarter-resolution costs"
cost_network: {kind: mccnn_fast, weights: pretrained}
cost_head: fast
max_disparity: 128
scale: 0.25
method: lrcr
aggregation: {enabled: true, p1: 0.4, p2: 4.0, gradient_scale: 0.5}
coarse_lrcr: {levels: 32, min_pool: 2}
lrcr: {hidden: [16, 16, 16, 16], head_channels: 64, steps: 5, variant: full, residual: true, share_views: true,
       regression: local, train_regression: local, local_radius: 2, normalize_input: true,
       comparative_channels: 16, accumulate: true, attention_gate: true, comparative_init: consistency}
weights: coarse.pt
pad_borders: true
postprocess: {subpixel: true, lr_check: true, lr_threshold: 1.0, lr_fill: weighted_median,
              median: true, bilateral: false, weighted_median: false}
