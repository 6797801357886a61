# The full-resolution LRCR of 64 levels (the shipped default before the coarse-to-fine default): the CPU LRCR of lrcr_cpu.yaml with successive updates gated by the learned error map
# (accumulate, attention_gate) and the weights of scripts/train_default.sh.
name: lrcr_full
description: "lrcr_full: LRCR (T = 5) over cross- and SGM-aggregated MC-CNN costs, full resolution; trained on synthetic data"
cost_network: {kind: mccnn_fast, weights: pretrained}
cost_head: fast
max_disparity: 64
scale: 1.0
method: lrcr
cross_aggregation: {enabled: true, intensity: 0.2, distance: 9, iterations: 2}
aggregation: {enabled: true, p1: 0.2, p2: 1.0, gradient_scale: 0.5}
lrcr: {hidden: [16, 16, 16, 16], head_channels: 64, steps: 5, variant: full, residual: true, share_views: true,
       regression: local, local_radius: 2, normalize_input: true, comparative_channels: 16,
       accumulate: true, attention_gate: true}
weights: lrcr_full.pt
pad_borders: true
postprocess: {subpixel: true, lr_check: true, lr_threshold: 0.5, lr_fill: weighted_median,
              median: false, bilateral: false, weighted_median: true}
