#!/usr/bin/env bash
# How much of default's refinement, and of its margin over the w/o atten ablation, is the seed: retrain both
# with other seeds (the committed configs, config/train/default_fine.yaml and default_fine_wo_atten.yaml, with
# --seed S), then score every run on Motorcycle (held out) and realdev (in-sample) with preset files pointing
# at each run's best.pt. Seed 0 is what ships (lrcr_ros/weights/fine_lrcr.pt, fine_lrcr_wo_atten.pt).
#   bash scripts/seed_study_fine.sh [SEED ...]      (default: 1 2; REALDEV=../shared/realdev, OUT=out/seed_fine)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
REALDEV=${REALDEV:-../shared/realdev}
OUT=${OUT:-out/seed_fine}
SEEDS=("$@")
[[ ${#SEEDS[@]} -gt 0 ]] || SEEDS=(1 2)
models=()
for seed in "${SEEDS[@]}"; do
  for v in full wo_atten; do
    run=runs/seed/${v}_s$seed
    cfg=config/train/default_fine.yaml base=default variant=""
    [[ $v == full ]] || { cfg=config/train/default_fine_$v.yaml base=default_$v variant=", variant: $v"; }
    $PY -m lrcr_ros train --config "$cfg" --seed "$seed" --output "$run" --no-progress
    cat > "$run.yaml" <<YAML
extends: $base
name: ${v}_s$seed
fine_lrcr: {channels: 8, steps: 4, downsample: 2$variant, weights: $PWD/$run/best.pt}
YAML
    models+=(--model "$run.yaml")
  done
done
$PY -m lrcr_ros evaluate --dataset motorcycle --rows "${models[@]}" --threads 2 --output "$OUT/motorcycle"
$PY -m lrcr_ros evaluate --dataset pairs --root "$REALDEV" --rows --no-steps-zero "${models[@]}" --threads 2 \
    --output "$OUT/pairs"
