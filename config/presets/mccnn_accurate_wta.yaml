# MC-CNN accurate (decision network on concatenated features) + WTA; slow on a CPU (a decision per disparity).
name: mccnn_accurate_wta
description: "pretrained MC-CNN accurate + WTA + post-processing"
cost_network: {kind: mccnn_accurate, weights: pretrained}
cost_head: decision
max_disparity: 64
scale: 0.5
method: wta
postprocess: {subpixel: true, median: true, bilateral: true}
