#!/usr/bin/env bash
# Copy stage 2's chosen checkpoint (best.pt: the best validation-pairs score so far) and its log, config, curves
# and choice (best.json) beside the shipped weights. Run after scripts/train_coarse.sh, or while stage 2 is still
# training to ship the best checkpoint so far.
set -euo pipefail
cd "$(dirname "$0")/.."
W=lrcr_ros/weights
R=runs/coarse/stage2
test -f "$R/best.pt" || { echo "no $R/best.pt yet: stage 2 has not validated" >&2; exit 1; }
cp "$R/best.pt" "$W/coarse.pt"
mkdir -p "$W/logs/coarse"
cp "$R/log.csv" "$R/config.json" "$R/best.json" "$W/logs/coarse/"
test -f "$R/curves.png" && cp "$R/curves.png" "$W/logs/coarse/"
# the stage-2 resume state (optimiser, schedule, epoch) lets a later session continue the same run
cp "$R/resume.pt" "$W/logs/coarse/resume.pt"
