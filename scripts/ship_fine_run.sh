# Sourced by train_fine.sh and train_fine_ablations.sh: ship_fine_run RUN WEIGHTS LOGS TITLE [FILE ...] copies
# RUN/best.pt to WEIGHTS, RUN's log.csv, config.json, best.json (and each FILE of RUN) into LOGS, and plots the
# curves there as LOGS/curves.png under TITLE. Needs $PY.
ship_fine_run() {
  local run=$1 weights=$2 logs=$3 title=$4
  shift 4
  test -f "$run/best.pt" || { echo "no $run/best.pt yet: the run has not validated" >&2; return 1; }
  cp "$run/best.pt" "$weights"
  mkdir -p "$logs"
  local extra=()
  for f in "$@"; do extra+=("$run/$f"); done
  cp "$run/log.csv" "$run/config.json" "$run/best.json" "${extra[@]}" "$logs/"
  "$PY" -c 'import sys; from lrcr_ros.train.log import plot_curves; plot_curves(*sys.argv[1:4])' \
    "$run/log.csv" "$logs/curves.png" "$title"
}
