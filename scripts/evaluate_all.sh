#!/usr/bin/env bash
# Regenerate the README's benchmark, accuracy tables and figures from the committed weights.
#   bash scripts/evaluate_all.sh [OUT]        (default OUT=out)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
OUT=${1:-out}
$PY -m lrcr_ros benchmark --presets default,fast,mccnn_wta,mccnn_sgm --steps-preset default --output "$OUT/benchmark"
# Table 1 on the real pair, with every benchmarked preset's accuracy beside its latency
$PY -m lrcr_ros evaluate --dataset motorcycle --benchmark "$OUT/benchmark/benchmark.json" \
    --output "$OUT/evaluate/motorcycle"
# the same ordering on the held-out synthetic test split
$PY -m lrcr_ros evaluate --dataset synthetic --frames 10 --synthetic-size 240x320 --output "$OUT/evaluate/synthetic"
# the paper's protocol (no post-processing), with where the errors are (left-right consistent pixels or not)
$PY -m lrcr_ros evaluate --dataset motorcycle --postprocess none --output "$OUT/evaluate/motorcycle_raw"
