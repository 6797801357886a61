#!/usr/bin/env bash
# The README's results on the committed weights: the benchmark (default, fast and the WTA baselines against
# StereoSGBM at the same range, 640x480), the real pairs of ../shared/realdev per domain (SGBM, default, fast and
# both at --steps 0, each pair at its own range), and Motorcycle (every step of default and fast, t = 0 the
# refinement skipped, beside the raw MC-CNN WTA and SGBM). Run it on an otherwise idle machine (stop any training
# first: the benchmark times are wall times).
#   bash scripts/readme_results.sh [OUT]      (default OUT=out/results; REALDEV=../shared/realdev)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
OUT=${1:-out/results}
REALDEV=${REALDEV:-../shared/realdev}
$PY -m lrcr_ros benchmark --presets default,fast,mccnn_sgm,mccnn_wta --sizes 320x240,640x480,1242x375 \
    --steps-preset default --threads 2 --output "$OUT/benchmark"
$PY -m lrcr_ros evaluate --dataset pairs --root "$REALDEV" --model default --model fast --threads 2 \
    --output "$OUT/pairs"
$PY -m lrcr_ros evaluate --dataset motorcycle --rows mccnn_wta --model default --model fast --threads 2 \
    --output "$OUT/motorcycle"
