#!/usr/bin/env bash
# Regenerate the README's benchmark, accuracy tables and figures from the committed weights.
#   bash scripts/evaluate_all.sh [OUT]        (default OUT=out)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
OUT=${1:-out}
source scripts/eval_sets.sh
$PY -m lrcr_ros benchmark --presets default,fast,mccnn_wta,mccnn_sgm --steps-preset default --output "$OUT/benchmark"
for name in "${EVAL_SETS[@]}"; do
  extra=()  # Motorcycle's table also gives every benchmarked preset's accuracy beside its latency
  [[ $name == motorcycle ]] && extra=(--benchmark "$OUT/benchmark/benchmark.json")
  $PY -m lrcr_ros evaluate ${EVAL_ARGS[$name]} "${extra[@]}" --output "$OUT/evaluate/$name"
done
