# The evaluation sets behind the README's tables: name -> arguments of `python -m lrcr_ros evaluate`.
# Sourced by evaluate_all.sh (the shipped weights) and seed_study.sh (the retrained runs), so both evaluate alike.
EVAL_SETS=(motorcycle motorcycle_raw synthetic synthetic_raw synthetic_photo synthetic_photo_raw)
declare -A EVAL_ARGS=(
  [motorcycle]="--dataset motorcycle"                                       # Table 1 on the real pair
  [motorcycle_raw]="--dataset motorcycle --postprocess none"                # the paper's protocol, error split
  [synthetic]="--dataset synthetic --frames 10 --synthetic-size 240x320"    # the held-out synthetic test split
  [synthetic_raw]="--dataset synthetic --frames 10 --synthetic-size 240x320 --postprocess none"
  # the same test seeds with photographs as the only textures, as the shipped stage 2 trains on
  [synthetic_photo]="--dataset synthetic --frames 10 --synthetic-size 240x320 --synthetic-set photo_texture_fraction=1.0"
  [synthetic_photo_raw]="--dataset synthetic --frames 10 --synthetic-size 240x320 --synthetic-set photo_texture_fraction=1.0 --postprocess none"
)
