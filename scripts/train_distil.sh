#!/usr/bin/env bash
# Distil the narrow MC-CNN tower (config/train/distil_tower_h32.yaml: the images of the 12 realdev pairs that
# train default's working-resolution LRCR, no ground truth; the other 5 pairs' images choose the checkpoint) and
# ship its best checkpoint as lrcr_ros/weights/mccnn_fast_h32.pt with its log, config, choice and resume state.
# Resumes from runs/distil_h32/resume.pt when interrupted, and a fresh clone continues the committed run
# (lrcr_ros/weights/logs/mccnn_fast_h32/resume.pt); FRESH=1 trains from scratch; SHIP_ONLY=1 ships the best
# checkpoint so far without training. About 35 minutes on two cores.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
R=runs/distil_h32
W=lrcr_ros/weights
L=$W/logs/mccnn_fast_h32
if [[ -z "${SHIP_ONLY:-}" ]]; then
  if [[ ! -f "$R/resume.pt" && -f "$L/resume.pt" && "${FRESH:-0}" != 1 ]]; then
    mkdir -p "$R"
    cp "$L/resume.pt" "$L/log.csv" "$L/best.json" "$R/"
    cp "$W/mccnn_fast_h32.pt" "$R/best.pt"
  fi
  $PY -m lrcr_ros train --config config/train/distil_tower_h32.yaml --no-progress
fi
source scripts/ship_fine_run.sh
ship_fine_run "$R" "$W/mccnn_fast_h32.pt" "$L" "MC-CNN tower distilled to 32 hidden channels (config/train/distil_tower_h32.yaml)" resume.pt
