# The WTA baseline of the paper's Table 1: pretrained MC-CNN fast costs, winner-takes-all, no aggregation,
# no post-processing.
name: mccnn_wta
description: "pretrained MC-CNN fast + WTA, raw (no post-processing)"
cost_network: {kind: mccnn_fast, weights: pretrained}
cost_head: fast
max_disparity: 64
scale: 1.0
method: wta
postprocess: {subpixel: false, median: false, bilateral: false}
