"""``train --config config/train/X.yaml``: the cost network on patches, the LRCR's stage 1 / stage 2, or the
working-resolution LRCR (``stage: fine_lrcr``), or a narrower MC-CNN tower distilled from the wheel's
(``stage: distil_tower``)."""
from __future__ import annotations

import argparse

from .config import load_train_config


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", required=True, help="training config YAML (config/train/*.yaml)")
    p.add_argument("--output", help="run folder (overrides the config's)")
    p.add_argument("--epochs", type=int, help="override the number of epochs")
    p.add_argument("--init-from", dest="init_from", help="checkpoint to start from (stage 2: stage 1's last.pt)")
    p.add_argument("--device", help="cpu or cuda (bf16 autocast on CUDA with amp: true)")
    p.add_argument("--threads", type=int, help="torch CPU threads")
    p.add_argument("--seed", type=int, help="override the seed")
    p.add_argument("--set", dest="settings", action="append", default=[], metavar="KEY=VALUE",
                   help="set any training setting (YAML value; dotted keys reach into mappings), e.g. "
                        "--set l1_cap=3 --set data.refresh_every=1 --set lrcr.accumulate=true; repeatable")
    p.add_argument("--no-progress", action="store_true", help="no progress bars (logs only)")


def run(args: argparse.Namespace) -> int:
    overrides = {"output": args.output, "epochs": args.epochs, "init_from": args.init_from,
                 "device": args.device, "threads": args.threads, "seed": args.seed}
    cfg = load_train_config(args.config, overrides, args.settings)
    if cfg.stage == "cost_net":
        from .cost_trainer import train_cost_net

        path = train_cost_net(cfg, progress=not args.no_progress)
    elif cfg.stage == "distil_tower":
        from .distil import train_distil_tower

        path = train_distil_tower(cfg)
    elif cfg.stage == "fine_lrcr":
        from .fine_trainer import train_fine_lrcr

        path = train_fine_lrcr(cfg)
    else:
        from .lrcr_trainer import train_lrcr

        path = train_lrcr(cfg, progress=not args.no_progress)
    print(f"checkpoint: {path}")
    return 0
