# Table 1 ablation: the learned error map replaced by the hand-made 1 - exp(-|D - D'|) map. See lrcr_cpu.yaml.
name: lrcr_wo_atten
description: "ablation: LRCR w/o atten (error map = 1 - exp(-abs(D - D')), T = 5"
cost_network: {kind: mccnn_fast, weights: pretrained}
cost_head: fast
max_disparity: 64
scale: 1.0
method: lrcr
cross_aggregation: {enabled: true, intensity: 0.2, distance: 9, iterations: 2}
aggregation: {enabled: true, p1: 0.2, p2: 1.0, gradient_scale: 0.5}
lrcr: {hidden: [16, 16, 16, 16], head_channels: 64, steps: 5, variant: wo_atten, residual: true, share_views: true,
       regression: local, local_radius: 2, normalize_input: true, comparative_channels: 16,
       accumulate: true, attention_gate: true}
weights: lrcr_wo_atten.pt
pad_borders: true
postprocess: {subpixel: true, lr_check: true, lr_threshold: 0.5, lr_fill: weighted_median,
              median: false, bilateral: false, weighted_median: true}
