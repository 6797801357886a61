# The paper's Scene Flow configuration: as paper_kitti with d_max 320. Untrained here (weights: null).
name: paper_sceneflow
description: "paper Scene Flow configuration (d_max 320, full width ConvLSTMs, T=5); untrained"
cost_network: {kind: highway_hybrid, channels: 64, blocks_per_stage: 1}
cost_head: hybrid
max_disparity: 320
scale: 1.0
method: lrcr
lrcr: {steps: 5, variant: full, residual: false, share_views: false, regression: soft}
weights: null
postprocess: {subpixel: true, median: true, bilateral: true}
