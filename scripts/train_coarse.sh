#!/usr/bin/env bash
# Reproduce lrcr_ros/weights/coarse.pt, the weights of the presets default and fast: stage 1 (non-recurrent), then
# stage 2 (T = 5), which keeps as best.pt the checkpoint scoring best on its five validation pairs of
# ../shared/realdev (config/train/coarse_stage2.yaml). Both resume from runs/coarse/*/resume.pt when interrupted,
# and a fresh clone continues the committed stage-2 run (lrcr_ros/weights/logs/coarse/resume.pt, from the
# committed stage 1), so a long stage 2 spans several sessions: rerun this script (stop it any time;
# bash scripts/ship_coarse.sh ships the best so far). FRESH=1 trains both stages from scratch; STAGE2_ONLY=1
# starts stage 2 again from the committed stage-1 weights (lrcr_ros/weights/coarse_stage1.pt).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
W=lrcr_ros/weights
R=runs/coarse/stage2
CONTINUE=0
if [[ ! -f "$R/resume.pt" && -f "$W/logs/coarse/resume.pt" && "${FRESH:-0}" != 1 && "${STAGE2_ONLY:-0}" != 1 ]]; then
  CONTINUE=1  # continue the committed run: its optimiser state, log and best choice
fi
if [[ "${STAGE2_ONLY:-0}" == 1 || $CONTINUE == 1 ]]; then
  mkdir -p runs/coarse/stage1
  cp "$W/coarse_stage1.pt" runs/coarse/stage1/last.pt
else
  $PY -m lrcr_ros train --config config/train/coarse_stage1.yaml --no-progress
  cp runs/coarse/stage1/last.pt "$W/coarse_stage1.pt"
  mkdir -p "$W/logs/coarse_stage1"
  cp runs/coarse/stage1/log.csv runs/coarse/stage1/config.json runs/coarse/stage1/curves.png "$W/logs/coarse_stage1/"
fi
if [[ $CONTINUE == 1 ]]; then
  mkdir -p "$R"
  cp "$W/logs/coarse/resume.pt" "$W/logs/coarse/log.csv" "$W/logs/coarse/best.json" "$R/"
  cp "$W/coarse.pt" "$R/best.pt"
fi
$PY -m lrcr_ros train --config config/train/coarse_stage2.yaml --no-progress
bash scripts/ship_coarse.sh
