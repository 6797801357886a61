#!/usr/bin/env bash
# How firm is the Table 1 ordering? Retrain the four stage-2 runs from the shipped stage 1 with other seeds
# (initial weights of the new layers, vertical jitter, batch order; the training pairs stay those of
# data.seed), then evaluate every run and tabulate mean and range per variant and step beside the shipped
# (seed 0) weights.
#   bash scripts/seed_study.sh [OUT]    (default OUT=out/seeds; SEEDS="1 2" by default; runs in runs/seeds/)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
OUT=${1:-out/seeds}
SEEDS=${SEEDS:-1 2}
W=lrcr_ros/weights
R=runs/seeds
mkdir -p "$R" "$OUT"
models=()
for s in $SEEDS; do
  for v in default wo_comp wo_atten nonrecurrent; do
    run="$R/${v}_seed$s"
    # resumes from $run/resume.pt if interrupted (and does nothing if the run is complete)
    $PY -m lrcr_ros train --config "config/train/${v}_stage2.yaml" --init-from "$W/stage1.pt" \
        --seed "$s" --output "$run" --no-progress
    models+=(--model "$run/last.pt")
  done
done
shipped=(--model default --model lrcr_wo_comp --model lrcr_wo_atten --model lrcr_nonrecurrent)
$PY -m lrcr_ros evaluate --dataset motorcycle --rows "${shipped[@]}" "${models[@]}" --output "$OUT/motorcycle"
$PY -m lrcr_ros evaluate --dataset motorcycle --postprocess none --rows "${shipped[@]}" "${models[@]}" \
    --output "$OUT/motorcycle_raw"
$PY -m lrcr_ros evaluate --dataset synthetic --frames 10 --synthetic-size 240x320 --rows "${shipped[@]}" \
    "${models[@]}" --output "$OUT/synthetic"
$PY -m lrcr_ros.eval.seeds "$OUT"/motorcycle/table1.json "$OUT"/motorcycle_raw/table1.json \
    "$OUT"/synthetic/table1.json > "$OUT/seeds.md"
cat "$OUT/seeds.md"
