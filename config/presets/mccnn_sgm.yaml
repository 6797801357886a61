# lrcr_full's input read out directly: pretrained MC-CNN fast + cross-based aggregation + SGM + WTA, with
# lrcr_full's post-processing (the classical MC-CNN pipeline; Table 1's "LRCR's input" row). The aggregation settings were
# chosen on held-out synthetic pairs (never on Motorcycle).
extends: lrcr_cpu
name: mccnn_sgm
description: "pretrained MC-CNN fast + cross-based aggregation + SGM (4 paths) + WTA + left-right check + post-processing"
method: wta
lrcr: null
