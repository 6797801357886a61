# fast as it shipped until 2026-12-17: quarter resolution, the LRCR pooled by 2. README, "Presets".
extends: fast
# the wheel's MC-CNN tower, which they were measured with (fast runs a distilled one since the ninth session)
cost_network: {weights: pretrained, hidden_channels: 0}
name: fast_quarter
description: "fast at quarter resolution, the LRCR pooled by 2"
scale: 0.25
coarse_lrcr: {levels: 32, min_pool: 2}
# fast's chain as it was when these were measured: T = 5 and the full-resolution step at +-4 px, 9x9 windows,
# SGM over the offsets (fast's step since the seventh session is +-2 px without SGM)
lrcr: {steps: 5}
postprocess: {full_res_step: true, full_res_radius: 4, full_res_window: 4, full_res_p1: 0.4, full_res_p2: 4.0}
