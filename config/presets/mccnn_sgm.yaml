# Pretrained MC-CNN fast costs, semi-global aggregation (4 paths, edge-aware P2), WTA, post-processing:
# the classical MC-CNN pipeline without its cross-based aggregation, and the input volume of the LRCR presets.
name: mccnn_sgm
description: "pretrained MC-CNN fast + SGM (4 paths) + WTA + left-right check + post-processing"
cost_network: {kind: mccnn_fast, weights: pretrained}
cost_head: fast
max_disparity: 64
scale: 1.0
method: wta
aggregation: {enabled: true, p1: 0.4, p2: 4.0, gradient_scale: 0.5}
pad_borders: true
postprocess: {subpixel: true, lr_check: true, lr_threshold: 1.0, median: true, bilateral: true}
