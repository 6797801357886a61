# Table 1 ablation of lrcr_full: the learned error map replaced by the hand-made 1 - exp(-|D - D'|) map.
extends: lrcr_full
name: lrcr_wo_atten
description: "ablation: LRCR w/o atten (error map = 1 - exp(-abs(D - D')), T = 5"
lrcr: {variant: wo_atten}
weights: lrcr_wo_atten.pt
