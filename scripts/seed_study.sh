#!/usr/bin/env bash
# How firm is the Table 1 ordering? Retrain the four stage-2 runs from the shipped stage 1 with other seeds
# (initial weights of the new layers, vertical jitter, batch order; the training pairs stay those of
# data.seed), evaluate every run as scripts/evaluate_all.sh evaluates the shipped weights, and tabulate mean and
# range per variant and step, the shipped weights (seed 0) included: their rows come from evaluate_all's tables
# (SHIPPED, default out/evaluate), which this script writes first where they are missing (after retraining the
# shipped weights, rerun evaluate_all.sh or delete those tables first: else the seed-0 column shows the old ones).
#   bash scripts/seed_study.sh [OUT]    (default OUT=out/seeds; SEEDS="1 2" by default; runs in runs/seeds/)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
OUT=${1:-out/seeds}
SEEDS=${SEEDS:-1 2}
W=lrcr_ros/weights
R=runs/seeds
source scripts/eval_sets.sh
# SETS: the evaluation sets to (re)evaluate, default all of eval_sets.sh; the tables then cover every set
# evaluated so far (e.g. SETS=synthetic_raw adds one set to an earlier study without redoing the others)
read -r -a sets <<< "${SETS:-${EVAL_SETS[*]}}"
for name in "${sets[@]}"; do  # checked before hours of training
  [[ -v "EVAL_ARGS[$name]" ]] || { echo "unknown evaluation set $name (scripts/eval_sets.sh has: ${EVAL_SETS[*]})" >&2; exit 2; }
done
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
SHIPPED=${SHIPPED:-out/evaluate}
for name in "${sets[@]}"; do
  if [[ ! -f "$SHIPPED/$name/table1.json" ]]; then  # the shipped weights' rows, as evaluate_all.sh writes them
    $PY -m lrcr_ros evaluate ${EVAL_ARGS[$name]} --output "$SHIPPED/$name"
  fi
  $PY -m lrcr_ros evaluate ${EVAL_ARGS[$name]} --rows "${models[@]}" --output "$OUT/$name"
done
tables=()
for name in "${EVAL_SETS[@]}"; do
  [[ -f "$OUT/$name/table1.json" ]] && tables+=("$SHIPPED/$name/table1.json" "$OUT/$name/table1.json")
done
$PY -m lrcr_ros.eval.seeds "${tables[@]}" > "$OUT/seeds.md"
$PY -m lrcr_ros.eval.seeds --metric epe "${tables[@]}" > "$OUT/seeds_epe.md"
cat "$OUT/seeds.md"
