# default's chain and weights at 5/8 resolution: between default_half.yaml and default. README, "Presets".
extends: default
name: default_s0625
description: "default at 5/8 resolution"
scale: 0.625
