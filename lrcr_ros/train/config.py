"""Training configuration (YAML under ``config/train``): what to train, on what data, for how long."""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ..errors import InputError
from ..settings import apply_settings

STAGES = ("cost_net", "lrcr_stage1", "lrcr_stage2", "fine_lrcr", "distil_tower")
LOSS_PIXELS = ("all", "noc")


@dataclass
class DataConfig:
    """Synthetic training data: ``train_samples`` pairs of ``height`` x ``width`` at the input resolution."""

    train_samples: int = 256
    val_samples: int = 16
    height: int = 128
    width: int = 256
    seed: int = 1
    val_seed: int = 1_000_003
    synthetic: dict[str, Any] = field(default_factory=dict)  # extra SyntheticConfig fields
    vertical_jitter: float = 0.5  # max |dy| (px) of a random sub-pixel vertical shift of the right image
    refresh_every: int = 0  # epochs between regenerating the training set with new seeds (0: never)
    # real pairs trained on beside the synthetic ones: {root: DIR, names: [...], repeats: N} (pairs folder
    # layout, lrcr_ros/data/pairs.py; left ground truth only). Each pair runs at its own range; its volumes are
    # computed once, and each of its N copies in the training set is a random crop of the synthetic pairs' size
    # at every batch. A root that does not exist is an error (the run would silently train on less).
    real_pairs: dict[str, Any] = field(default_factory=dict)


@dataclass
class TrainConfig:
    """One training run. ``preset`` is the model being trained (a preset name or file, or an inline mapping)."""

    stage: str = "lrcr_stage1"
    preset: Any = "default"
    name: str = "run"
    output: str = "runs/run"
    init_from: str | None = None  # checkpoint to start from (stage 2 starts from stage 1)
    steps: int = 1  # recurrent steps while training (stage 1: 1, stage 2: 5)
    variant: str | None = None  # override the preset's LRCR variant (ablations)
    lrcr: dict[str, Any] = field(default_factory=dict)  # LRCR settings over the preset's (e.g. accumulate: true)
    epochs: int = 10
    batch_size: int = 4
    optimizer: str = "adam"  # adam | sgd (the paper: SGD, lr 0.01, /10 every few epochs)
    lr: float = 1e-3
    lr_step_epochs: int = 0  # divide lr by lr_gamma every this many epochs (0: constant)
    lr_gamma: float = 0.1
    weight_decay: float = 0.0
    grad_clip: float = 1.0
    peak_loss_weight: float = 0.0  # add this x the cross-entropy at the true disparity to the L1 (0: the paper)
    l1_cap: float = 0.0  # truncate each pixel's L1 at this many px (0: plain L1, the paper)
    # which labelled pixels the LRCR's training loss counts: all (the paper) or noc, only those visible in the
    # other view (where the data says so; validation always counts all labelled pixels)
    loss_pixels: str = "all"
    # weight of step t of T in the loss: step_gamma ** (T - t), normalised to sum 1 (1.0: the paper's equal
    # weights; below 1 the later steps count more, as RAFT's 0.8)
    step_gamma: float = 1.0
    seed: int = 0
    device: str = "cpu"
    amp: bool = False  # bf16 autocast on CUDA
    threads: int | None = None
    val_every: int = 1  # epochs
    checkpoint_every: int = 1  # epochs
    real_validation: bool = True  # log metrics on the Motorcycle pair (monitoring only, never trained on)
    # real pairs that choose the checkpoint: {root: DIR, names: [...]} (lrcr_ros/data/pairs.py's layout); every
    # validation then scores them (geometric mean over domains of the headline errors, each pair at its own
    # range) and keeps the best so far as best.pt. A root that does not exist skips it with a warning.
    validation_pairs: dict[str, Any] = field(default_factory=dict)
    val_every_iterations: int = 0  # also validate every this many iterations (0: at epoch ends only)
    data: DataConfig = field(default_factory=DataConfig)
    # cost-network patch training
    patches_per_batch: int = 256
    hinge_margin: float = 0.2
    bce_weight: float = 0.8
    hinge_weight: float = 0.2
    debug_dump_rank_weights: bool = False  # distributed test: every rank saves its final weights
    # the working-resolution LRCR (stage fine_lrcr): iterations in all, and the rows of each training strip
    iterations: int = 0
    crop_rows: int = 48
    augment: bool = False  # random upside-down and mirrored (views swapped) strips
    synthetic_pairs: int = 0  # generated pairs (data.height x data.width, data.synthetic) beside the real ones
    # the training pairs also captured at these working scales (the preset's ``scale`` replaced): the same images
    # seen as a camera of lower resolution would see them (validation stays at the preset's scale)
    train_scales: list[float] = field(default_factory=list)
    # the working-resolution LRCR's error map supervised too: this weight x the binary cross-entropy of each step's
    # map against "the step's disparity is off by more than error_threshold working px" (0: the map learns only
    # through the disparity loss, the paper)
    error_weight: float = 0.0
    error_threshold: float = 2.0
    # stage distil_tower: lrcr_ros/train/distil.py's DistilConfig (hidden_channels, crop_width, levels, scales, ...)
    distil: dict[str, Any] = field(default_factory=dict)
    cache_dir: str | None = "runs/cache"  # training volumes shared by runs with the same inputs (None: off)

    def __post_init__(self) -> None:
        if self.stage not in STAGES:
            raise InputError(f"stage must be one of {', '.join(STAGES)}, not {self.stage!r}")
        if isinstance(self.data, dict):
            unknown = sorted(set(self.data) - set(DataConfig.__dataclass_fields__))
            if unknown:
                raise InputError(f"unknown data settings: {', '.join(unknown)}")
            self.data = DataConfig(**self.data)
        if self.loss_pixels not in LOSS_PIXELS:
            raise InputError(f"loss_pixels must be one of {', '.join(LOSS_PIXELS)}, not {self.loss_pixels!r}")
        if not isinstance(self.lrcr, dict):
            raise InputError(f"lrcr must be a mapping of LRCR settings (e.g. {{accumulate: true}}), not {self.lrcr!r}")
        if self.l1_cap < 0:
            raise InputError(f"l1_cap must be 0 (plain L1) or a positive number of pixels, not {self.l1_cap!r}")
        if self.error_weight < 0 or self.error_threshold <= 0:
            raise InputError(f"error_weight must be >= 0 and error_threshold > 0, not {self.error_weight!r} and "
                             f"{self.error_threshold!r}")
        if not 0.0 < self.step_gamma <= 1.0:
            raise InputError(f"step_gamma must be in (0, 1], not {self.step_gamma!r}")
        if not isinstance(self.train_scales, list) or any(
                not isinstance(x, (int, float)) or not 0.05 <= float(x) <= 1.0 for x in self.train_scales):
            raise InputError(f"train_scales must be a list of scales in [0.05, 1], not {self.train_scales!r}")
        if self.optimizer not in ("adam", "sgd"):
            raise InputError(f"optimizer must be adam or sgd, not {self.optimizer!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def load_train_config(path: str | Path, overrides: dict[str, Any] | None = None,
                      settings: list[str] | None = None) -> TrainConfig:
    """Read a YAML training config; ``overrides`` (e.g. from the command line) replace top-level keys, then
    ``settings`` (``KEY=VALUE``, see :func:`apply_settings`) set any key."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"no such training config: {path}")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise InputError(f"training config {path} is not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise InputError(f"training config {path} must be a mapping of settings, not {type(data).__name__}")
    data.update({k: v for k, v in (overrides or {}).items() if v is not None})
    data = apply_settings(data, settings or [])
    unknown = sorted(set(data) - set(TrainConfig.__dataclass_fields__))
    if unknown:
        raise InputError(f"{path}: unknown training settings {', '.join(unknown)}")
    return TrainConfig(**data)


def synthetic_config(cfg: TrainConfig, max_disparity: int):
    """The generator's settings for a run: the data block's size, the model's range, then its extra fields."""
    from ..data.synthetic import SyntheticConfig

    fields = {"height": cfg.data.height, "width": cfg.data.width, "max_disparity": int(max_disparity),
              **cfg.data.synthetic}
    return SyntheticConfig.from_dict(fields)
