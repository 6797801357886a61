#!/usr/bin/env bash
# Regenerate the README's accuracy tables and figures from the committed weights, then the benchmark.
#   bash scripts/evaluate_all.sh [OUT]        (default OUT=out)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
OUT=${1:-out}
$PY -m lrcr_ros evaluate --dataset motorcycle --output "$OUT/evaluate/motorcycle"
$PY -m lrcr_ros evaluate --dataset synthetic --frames 10 --synthetic-size 240x320 --output "$OUT/evaluate/synthetic"
$PY -m lrcr_ros benchmark --presets default,fast,mccnn_wta,mccnn_sgm,lrcr_tiny --output "$OUT/benchmark"
# accuracy against latency: the Motorcycle table joined with the benchmark's 640x480 latencies
$PY -m lrcr_ros evaluate --dataset motorcycle --rows mccnn_wta mccnn_sgm default --output "$OUT/evaluate/latency" \
    --benchmark "$OUT/benchmark/benchmark.json"
