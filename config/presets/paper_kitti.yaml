# The paper's KITTI 2015 configuration: constant highway hybrid costs, d_max 228, ConvLSTMs of d, 2d, 2d, d
# channels, three 1x1 convolutions of d channels, T = 5, two parallel view networks, global soft-argmin.
# Untrained here (weights: null): a GPU-sized model, kept for training on real data and for the benchmark.
name: paper_kitti
description: "paper KITTI configuration (d_max 228, full width ConvLSTMs, T=5); untrained"
cost_network: {kind: highway_hybrid, channels: 64, blocks_per_stage: 1}
cost_head: hybrid
max_disparity: 228
scale: 1.0
method: lrcr
lrcr: {steps: 5, variant: full, residual: false, share_views: false, regression: soft}
weights: null
postprocess: {subpixel: true, median: true, bilateral: true}
