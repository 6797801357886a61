# The previous default (until 2026-12-21): default's chain with the coarse LRCR (T = 5) before the fine read-out
# instead of the working-resolution LRCR after the fill. With default's post-processing of the seventh session (the
# edge median): in-sample realdev 6.05 against default's 5.83; on the held-out Motorcycle bad-2 8.09 % against
# 8.16 % and bad-1 12.42 % against 12.06 % (t = 5 and t = 4). On 2026-12-21, before the edge median: realdev 6.26
# against 5.99, Motorcycle bad-2 8.57 % against 8.66 %, 0.86 times default's latency (docs/benchmark.md).
extends: default
name: default_coarse_lrcr
description: "default with the coarse LRCR (T = 5) instead of the working-resolution LRCR (the default before 2026-12-21)"
fine_lrcr: null
