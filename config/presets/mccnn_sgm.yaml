# Pretrained MC-CNN fast costs, cross-based aggregation, semi-global aggregation (4 paths, edge-aware P2), WTA,
# post-processing: the classical MC-CNN pipeline, and the input volume of the LRCR presets. The aggregation
# settings were chosen on held-out synthetic pairs (never on Motorcycle).
name: mccnn_sgm
description: "pretrained MC-CNN fast + cross-based aggregation + SGM (4 paths) + WTA + left-right check + post-processing"
cost_network: {kind: mccnn_fast, weights: pretrained}
cost_head: fast
max_disparity: 64
scale: 1.0
method: wta
cross_aggregation: {enabled: true, intensity: 0.2, distance: 9, iterations: 2}
aggregation: {enabled: true, p1: 0.2, p2: 1.0, gradient_scale: 0.5}
pad_borders: true
postprocess: {subpixel: true, lr_check: true, lr_threshold: 0.5, lr_fill: weighted_median,
              median: false, bilateral: false, weighted_median: true}
