#!/usr/bin/env bash
# Train the shipped default's working-resolution LRCR (config/train/default_fine.yaml: 12 realdev pairs train,
# the other 5 choose the checkpoint) and ship its best checkpoint, log, config, choice and resume state beside
# the weights. Resumes from runs/default/fine/resume.pt when interrupted, and a fresh clone continues the
# committed run (lrcr_ros/weights/logs/fine_lrcr/resume.pt); FRESH=1 trains from scratch; SHIP_ONLY=1 ships
# the best checkpoint so far without training.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
R=runs/default/fine
W=lrcr_ros/weights
L=$W/logs/fine_lrcr
if [[ -z "${SHIP_ONLY:-}" ]]; then
  if [[ ! -f "$R/resume.pt" && -f "$L/resume.pt" && "${FRESH:-0}" != 1 ]]; then
    mkdir -p "$R"  # continue the committed run: its optimiser state, log and best choice
    cp "$L/resume.pt" "$L/log.csv" "$L/best.json" "$R/"
    cp "$W/fine_lrcr.pt" "$R/best.pt"
  fi
  $PY -m lrcr_ros train --config config/train/default_fine.yaml --no-progress
fi
source scripts/ship_fine_run.sh
ship_fine_run "$R" "$W/fine_lrcr.pt" "$L" "working-resolution LRCR (config/train/default_fine.yaml)" resume.pt
