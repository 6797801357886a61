# default's chain and weights at half resolution (the LRCR pooled by 2, as it was trained): about half the time
# of default, for a CPU without AMX (where default's features run in float32). README, "Presets".
extends: default
name: default_half
description: "default at half resolution (the LRCR pooled by 2, as trained)"
scale: 0.5
