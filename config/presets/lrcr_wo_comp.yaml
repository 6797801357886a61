# Table 1 ablation of lrcr_full: each view alone, no left-right comparison (no error map, so no gate).
extends: lrcr_cpu
name: lrcr_wo_comp
description: "ablation: LRCR w/o comp (each view alone, no error map), T = 5"
lrcr: {variant: wo_comp, accumulate: true}
weights: lrcr_wo_comp.pt
