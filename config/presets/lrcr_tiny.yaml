# A tiny LRCR for quick experiments and tests: half resolution, 16 disparity levels at the working
# resolution (max_disparity 32), 8-channel ConvLSTMs. Untrained until you train it (config/train/tiny_*.yaml).
name: lrcr_tiny
description: "tiny LRCR (half resolution, 8-channel ConvLSTMs); untrained unless trained with config/train/tiny_*.yaml"
cost_network: {kind: mccnn_fast, weights: pretrained}
cost_head: fast
max_disparity: 32
scale: 0.5
method: lrcr
aggregation: {enabled: true, p1: 0.4, p2: 4.0, gradient_scale: 0.5}
lrcr: {hidden: [8, 8, 8, 8], head_channels: 16, steps: 3, variant: full, residual: true, share_views: true,
       regression: local, normalize_input: true}
weights: null
pad_borders: true
postprocess: {subpixel: true, median: true, bilateral: false}
