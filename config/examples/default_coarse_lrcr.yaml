# The previous default (until 2026-12-21): default's chain with the coarse LRCR (T = 5) before the fine read-out
# instead of the working-resolution LRCR after the fill. In-sample realdev 6.26 against default's 5.99; on the
# held-out Motorcycle bad-2 8.57 % against 8.66 %; 0.86 times default's latency (docs/benchmark.md).
extends: default
name: default_coarse_lrcr
description: "default with the coarse LRCR (T = 5) instead of the working-resolution LRCR (the default before 2026-12-21)"
fine_lrcr: null
