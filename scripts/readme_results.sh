#!/usr/bin/env bash
# The README's results on the committed weights: the benchmark (default, fast and the WTA baselines against
# StereoSGBM at the same range, 640x480; default and fast again, three times 9 runs, for the latency row, and
# default against the previous default, config/examples/default_coarse_lrcr.yaml), the real pairs of
# ../shared/realdev per domain (SGBM, default, fast and both at --steps 0, each pair at its own range),
# Motorcycle (every step of default and fast, t = 0 the refinement skipped, beside the raw MC-CNN WTA and SGBM;
# default against its three ablations there and on realdev), default and fast again with the cost network in
# float32 (what a CPU without AVX-512 BF16 runs; where it has it, auto picks bfloat16), and the scale trade of
# the presets table (config/examples/). Run it on an otherwise idle machine (stop any training first: the
# benchmark times are wall times).
#   bash scripts/readme_results.sh [OUT]      (default OUT=out/results; REALDEV=../shared/realdev)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
OUT=${1:-out/results}
REALDEV=${REALDEV:-../shared/realdev}
$PY -m lrcr_ros benchmark --presets default,fast,mccnn_sgm,mccnn_wta --sizes 320x240,640x480,1242x375 \
    --steps-preset default --threads 2 --output "$OUT/benchmark"
# the README's latency row: default and fast at 640x480 again, 9 timed runs each, three times (this host's
# timings vary between runs by a fifth or more, and by more while other tenants load it)
for run in benchmark_headline benchmark_headline_rerun1 benchmark_headline_rerun2; do
    $PY -m lrcr_ros benchmark --presets default,fast --sizes 640x480 --runs 9 --budget-s 20 --threads 2 \
        --cold-start none --no-scaling --output "$OUT/$run"
done
# the previous default (the coarse LRCR instead of the working-resolution one) against this one, in one run
$PY -m lrcr_ros benchmark --presets default,config/examples/default_coarse_lrcr.yaml --sizes 640x480 --runs 9 \
    --budget-s 20 --threads 2 --cold-start none --no-scaling --output "$OUT/benchmark_previous_default"
$PY -m lrcr_ros evaluate --dataset pairs --root "$REALDEV" --model default --model fast --threads 2 \
    --output "$OUT/pairs"
$PY -m lrcr_ros evaluate --dataset motorcycle --rows mccnn_wta --model default --model fast --threads 2 \
    --output "$OUT/motorcycle"
# accurate (default's chain at the input resolution): realdev, Motorcycle, and its 640x480 latency and ranges
$PY -m lrcr_ros evaluate --dataset pairs --root "$REALDEV" --rows --model accurate --threads 2 \
    --output "$OUT/pairs_accurate"
$PY -m lrcr_ros evaluate --dataset motorcycle --rows --model accurate --threads 2 --output "$OUT/motorcycle_accurate"
$PY -m lrcr_ros benchmark --presets accurate --sizes 640x480 --runs 9 --budget-s 30 --threads 2 --cold-start none \
    --no-scaling --output "$OUT/benchmark_accurate"
$PY -m lrcr_ros benchmark --presets accurate --sizes 640x480 --runs 3 --threads 2 --disparity-preset accurate \
    --disparities 128,256,384,512 --max-steps 1 --cold-start none --output "$OUT/benchmark_accurate_ranges"
# default's refinement against its three ablations (config/presets/default_{wo_atten,wo_comp,nonrecurrent}.yaml,
# trained by scripts/train_fine_ablations.sh the same way): Motorcycle (held out) and realdev (in-sample)
$PY -m lrcr_ros evaluate --dataset motorcycle --rows --model default --model default_wo_atten \
    --model default_wo_comp --model default_nonrecurrent --threads 2 --output "$OUT/motorcycle_ablations"
$PY -m lrcr_ros evaluate --dataset pairs --root "$REALDEV" --rows --no-steps-zero --threads 2 \
    --model default_wo_atten --model default_wo_comp --model default_nonrecurrent --output "$OUT/pairs_ablations"
$PY -m lrcr_ros benchmark --presets default,fast --sizes 640x480 --runs 3 --threads 2 --precision float32 \
    --cold-start none --max-steps 1 --output "$OUT/benchmark_float32"
# the README's scale trade: default's and fast's chains at other scales (config/examples/), realdev and 640x480
$PY -m lrcr_ros evaluate --dataset pairs --root "$REALDEV" --rows --no-steps-zero --threads 2 \
    --model config/examples/default_half.yaml --model config/examples/default_s0625.yaml \
    --model config/examples/fast_quarter.yaml --model config/examples/fast_s03.yaml --output "$OUT/pairs_scales"
$PY -m lrcr_ros benchmark --presets config/examples/default_half.yaml,config/examples/default_s0625.yaml,config/examples/fast_quarter.yaml,config/examples/fast_s03.yaml \
    --sizes 640x480 --runs 3 --threads 2 --cold-start none --max-steps 1 --output "$OUT/benchmark_scales"
$PY -m lrcr_ros benchmark --presets config/examples/default_half.yaml --sizes 640x480 --runs 3 --threads 2 \
    --precision float32 --cold-start none --max-steps 1 --scaling-preset config/examples/default_half.yaml \
    --output "$OUT/benchmark_half_float32"
# fast's previous chain (config/examples/fast_mccnn.yaml: the wheel's tower at 0.45) and the previous default
# (config/examples/default_coarse_lrcr.yaml): realdev, Motorcycle, and fast_mccnn's 640x480 latency beside fast's
$PY -m lrcr_ros evaluate --dataset pairs --root "$REALDEV" --rows --threads 2 \
    --model config/examples/fast_mccnn.yaml --model config/examples/default_coarse_lrcr.yaml --output "$OUT/pairs_examples"
$PY -m lrcr_ros evaluate --dataset motorcycle --rows --threads 2 --model config/examples/fast_mccnn.yaml \
    --model config/examples/default_coarse_lrcr.yaml --output "$OUT/motorcycle_examples"
$PY -m lrcr_ros benchmark --presets default,fast,config/examples/fast_mccnn.yaml --sizes 640x480 --runs 9 \
    --budget-s 20 --threads 2 --cold-start none --no-scaling --output "$OUT/benchmark_fast_mccnn"
