# fast as it shipped until the ninth session (2026-12-22): the mccnn wheel's MC-CNN fast tower (64 channels in
# every convolution) at 0.45 of the input resolution, and the full-resolution step without SGM over its offsets.
# Measured on the 2-core AVX2 EPYC, int8 (docs/research.md, "2026-12-22 (12)" and "(15)"): realdev 8.15 (KITTI
# 2.33, Middlebury 9.19, Scene Flow 25.30; in-sample), Motorcycle bad-2 11.17 %, bad-1 16.10 % (held out),
# 640x480 benchmark medians 273-291 ms on a quiet host. The distilled tower of today's fast gives 7.88 and 9.92 %
# in about 0.93x this chain's time.
extends: fast
name: fast_mccnn
description: "fast's previous chain: the wheel's MC-CNN tower at 0.45, the full-resolution step without SGM"
scale: 0.45
cost_network: {weights: pretrained, hidden_channels: 0}
postprocess: {full_res_p1: 0.0, full_res_p2: 0.0}
