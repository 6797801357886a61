# The full-resolution LRCR of 64 levels (the shipped default before the coarse-to-fine one): the CPU LRCR of
# lrcr_cpu.yaml with successive updates gated by the learned error map (accumulate, attention_gate) and the
# weights of scripts/train_default.sh. Table 1's LRCR row, with its three ablations.
extends: lrcr_cpu
name: lrcr_full
description: "lrcr_full: LRCR (T = 5) over cross- and SGM-aggregated MC-CNN costs, full resolution; trained on synthetic data"
lrcr: {accumulate: true, attention_gate: true}
weights: lrcr_full.pt
