#!/usr/bin/env bash
# Train the three ablations of default's working-resolution LRCR (config/presets/default_{wo_atten,wo_comp,
# nonrecurrent}.yaml) with config/train/default_fine_<variant>.yaml (default's own training config with the
# ablated preset: the same 12 realdev pairs, 1500 iterations, seed and validation-chosen checkpoint), one after
# another, and ship each best checkpoint as lrcr_ros/weights/fine_lrcr_<variant>.pt with its log, curves, config
# and choice in lrcr_ros/weights/logs/fine_lrcr_<variant>/. An interrupted run resumes from runs/default/fine_<variant>/.
#   bash scripts/train_fine_ablations.sh [VARIANT ...]      (default: wo_atten wo_comp nonrecurrent)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
source scripts/ship_fine_run.sh
W=lrcr_ros/weights
VARIANTS=("$@")
[[ ${#VARIANTS[@]} -gt 0 ]] || VARIANTS=(wo_atten wo_comp nonrecurrent)
for variant in "${VARIANTS[@]}"; do
  R=runs/default/fine_$variant
  L=$W/logs/fine_lrcr_$variant
  $PY -m lrcr_ros train --config "config/train/default_fine_$variant.yaml" --no-progress
  ship_fine_run "$R" "$W/fine_lrcr_$variant.pt" "$L" \
    "working-resolution LRCR, $variant ablation (config/train/default_fine_$variant.yaml)"
done
