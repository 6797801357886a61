# The CPU-sized LRCR architecture that `default` and its ablations are trained with (weights: null here), with
# their post-processing, so that a checkpoint trained from it (`--model runs/X/last.pt`) runs default's pipeline.
# Full resolution, 64 disparity levels; pretrained MC-CNN fast costs aggregated cross-based then by SGM (4 paths) form the
# input volume; 4 ConvLSTM layers of 16 channels (the paper: d, 2d, 2d, d with d = d_max); three 1x1
# convolutions of 64 channels; residual cost head; one weight set for both views (right view mirrored).
name: lrcr_cpu
description: "CPU LRCR architecture (full resolution, CBCA + SGM-aggregated MC-CNN costs, 16-channel ConvLSTMs)"
cost_network: {kind: mccnn_fast, weights: pretrained}
cost_head: fast
max_disparity: 64
scale: 1.0
method: lrcr
cross_aggregation: {enabled: true, intensity: 0.2, distance: 9, iterations: 2}
aggregation: {enabled: true, p1: 0.2, p2: 1.0, gradient_scale: 0.5}
lrcr: {hidden: [16, 16, 16, 16], head_channels: 64, steps: 5, variant: full, residual: true, share_views: true,
       regression: local, local_radius: 2, normalize_input: true, comparative_channels: 16}
weights: null
pad_borders: true
postprocess: {subpixel: true, lr_check: true, lr_threshold: 0.5, lr_fill: weighted_median,
              median: false, bilateral: false, weighted_median: true}
