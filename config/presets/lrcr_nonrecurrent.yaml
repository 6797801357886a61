# Table 1 ablation of lrcr_full: one step (T = 1), trained with the same budget.
extends: lrcr_cpu
name: lrcr_nonrecurrent
description: "ablation: non-recurrent LRCR (T = 1), trained with the same budget"
lrcr: {steps: 1, variant: nonrecurrent, accumulate: true}
weights: lrcr_nonrecurrent.pt
