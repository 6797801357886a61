#!/usr/bin/env bash
# Reproduce the full-resolution LRCR lrcr_full (the default before the coarse-to-fine one) and its Table 1 ablations
# (lrcr_ros/weights/): stage 1 once, then stage 2 of lrcr_full (full LRCR) and
# of each ablation with the same budget. Each run's checkpoint, config, log and curves are copied beside the
# weights. Runs resume from runs/default/*/resume.pt if interrupted. STAGE2_ONLY=1 keeps stage 1 as shipped
# (copied from lrcr_ros/weights/stage1.pt) and retrains the four stage-2 runs from it.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
W=lrcr_ros/weights
mkdir -p "$W/logs"
ship() {  # ship RUN_DIR NAME
  cp "$1/last.pt" "$W/$2.pt"
  mkdir -p "$W/logs/$2"
  cp "$1/log.csv" "$1/config.json" "$1/curves.png" "$W/logs/$2/"
}
if [[ "${STAGE2_ONLY:-0}" == 1 ]]; then
  mkdir -p runs/default/stage1
  cp "$W/stage1.pt" runs/default/stage1/last.pt
else
  $PY -m lrcr_ros train --config config/train/default_stage1.yaml --no-progress
  ship runs/default/stage1 stage1
fi
for cfg in default_stage2 wo_comp_stage2 wo_atten_stage2 nonrecurrent_stage2; do
  $PY -m lrcr_ros train --config config/train/$cfg.yaml --no-progress
done
ship runs/default/stage2_full lrcr_full
ship runs/default/stage2_wo_comp lrcr_wo_comp
ship runs/default/stage2_wo_atten lrcr_wo_atten
ship runs/default/stage2_nonrecurrent lrcr_nonrecurrent
