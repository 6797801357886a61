# The coarse-to-fine LRCR architecture that `default` and `fast` run (weights: null here; trained by
# config/train/coarse_stage1.yaml and coarse_stage2.yaml at this half resolution, then default runs it at 3/4 and
# fast at 3/8). Pretrained MC-CNN fast costs at half resolution with
# as many levels as the range needs there, SGM (4 paths); the LRCR refines that volume pooled by 2 or more
# (lrcr_ros/model/coarse.py) to 32 levels, so one set of weights serves any range from 16 to 512 px; the refined
# coarse disparity is read back into the half-resolution volume (best cost within +-f levels, parabola sub-pixel).
# The ConvLSTM also sees each view's MC-CNN features at its resolution (context_channels: 64), computed once per
# frame with the volume's part of its first convolution: where the costs are ambiguous it sees which pixels look alike.
name: lrcr_coarse
description: "coarse-to-fine LRCR architecture (half-resolution MC-CNN + SGM costs, LRCR of 32 levels on the pooled volume)"
cost_network: {kind: mccnn_fast, weights: pretrained}
cost_head: fast
max_disparity: 128
scale: 0.5
method: lrcr
aggregation: {enabled: true, p1: 0.4, p2: 4.0, gradient_scale: 0.5}
coarse_lrcr: {levels: 32, min_pool: 2}
lrcr: {hidden: [16, 16, 16, 16], head_channels: 64, steps: 5, variant: full, residual: true, share_views: true,
       regression: local, train_regression: local, local_radius: 2, normalize_input: true,
       comparative_channels: 16, accumulate: true, attention_gate: true, comparative_init: consistency,
       context_channels: 64}
weights: null
pad_borders: true
postprocess: {subpixel: true, lr_check: true, lr_threshold: 1.0, lr_fill: weighted_median,
              median: true, bilateral: false, weighted_median: false}
