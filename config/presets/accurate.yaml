# default's chain and weights at the input resolution (scale 1.0 instead of 3/4): for a robot that can spend about
# 1.7 s and 1.2 GB per 640x480 pair on two cores (twice default's time). On the 17 realdev pairs 5.42 against
# default's 5.83 (in-sample: the same pairs trained and chose default's weights), on Motorcycle (held out) bad-2
# 6.70 against 8.16 % and bad-1 9.13 against 11.15 % for StereoSGBM (README, "Presets"; docs/research.md,
# "2026-12-22 (11)"). Images larger than 640x480 cost in proportion to their pixels: set the node's input_scale.
extends: default
name: accurate
description: "accurate: default's chain and weights at full resolution (about twice default's time and memory)"
scale: 1.0
