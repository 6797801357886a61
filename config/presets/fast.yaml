# The latency preset for a CPU: half resolution, pretrained MC-CNN fast costs, SGM (4 paths), WTA with
# parabola sub-pixel read-out, left-right check with background filling, median filter (the bilateral filter
# did not help at this resolution: Motorcycle bad-2 11.2 % with it, 10.7 % without). No LRCR: on this
# 2-core CPU the learned refinement does not fit the 1.5 s budget of a 640x480 pair (see README).
name: fast
description: "fast: half resolution, pretrained MC-CNN fast + SGM + WTA + left-right check (no LRCR)"
cost_network: {kind: mccnn_fast, weights: pretrained}
cost_head: fast
max_disparity: 64
scale: 0.5
method: wta
pad_borders: true
aggregation: {enabled: true, p1: 0.4, p2: 4.0, gradient_scale: 0.5}
postprocess: {subpixel: true, lr_check: true, lr_threshold: 1.0, median: true, bilateral: false}
