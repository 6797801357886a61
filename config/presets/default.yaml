# Interim default until the trained LRCR lands (issue 3): pretrained MC-CNN fast costs, winner-takes-all,
# sub-pixel enhancement, median and bilateral filtering, at full resolution.
name: default
description: "interim default: pretrained MC-CNN fast + WTA + post-processing (no LRCR yet)"
cost_network: {kind: mccnn_fast, weights: pretrained}
cost_head: fast
max_disparity: 64
scale: 1.0
method: wta
postprocess: {subpixel: true, median: true, bilateral: true}
