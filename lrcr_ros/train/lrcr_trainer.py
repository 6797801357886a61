"""The LRCR's two training stages (the paper's "Training" section): stage 1 non-recurrent (T = 1), stage 2 from stage 1, T = 5.

L1 over labelled pixels at every step for both views. The cost network (and aggregation) is frozen: its
volumes are computed once per synthetic pair (:mod:`.volumes`). Checkpoints every epoch (``last.pt`` is a
loadable model; ``resume.pt`` adds the optimiser and RNG state), a CSV log, a plot of the curves, fixed seeds,
DistributedDataParallel under torchrun.
"""
from __future__ import annotations

import hashlib
import json
import random
import time
from collections.abc import Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import Tensor
from torch.nn.parallel import DistributedDataParallel

from ..checkpoint import read_checkpoint, write_checkpoint
from ..data.sample import StereoSample
from ..errors import InputError
from ..model.lrcr import LRCR, LRCROutput
from ..model.stereo_model import StereoModel, saved_lrcr_settings
from ..presets import Preset, resolve_model
from .config import TrainConfig, synthetic_config
from .distributed import DistInfo, init_distributed, mean_across_ranks, shutdown_distributed
from .log import CSVLog, plot_curves
from .volumes import VolumeBatch, VolumeSet, volumes_of

if TYPE_CHECKING:
    from ..data.pairs import PairFolder

LOG_COLUMNS = ["iteration", "epoch", "lr", "loss", "loss_first", "loss_last", "val_epe", "val_bad2",
               "val_epe_first", "val_bad2_first", "real_epe", "real_bad2", "pairs_geo", "pairs_geo_steps0",
               "seconds"]


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def masked_l1(pred: Tensor, gt: Tensor, valid: Tensor, cap: float = 0.0) -> Tensor:
    """Mean |pred - gt| over labelled pixels (equation (3)); 0 if a batch has none.

    ``cap > 0`` truncates each pixel's error at ``cap`` px: pixels already off by more than that add a constant
    and no gradient, so the loss spends itself on pixels near the bad-N thresholds instead of on outliers.
    """
    n = valid.sum()
    err = (pred - gt).abs()
    if cap > 0:
        err = err.clamp(max=cap)
    return err.mul(valid).sum() / n.clamp_min(1)


def peak_loss(cost: Tensor, gt: Tensor, valid: Tensor) -> Tensor:
    """Cross-entropy of ``softmax(-cost)`` against the true disparity, split between its two nearest levels.

    Rewards one sharp peak at the right disparity (what a winner-takes-all or local read-out returns), where
    the L1 of the soft-argmin alone is satisfied by a blend of two peaks.
    """
    dnum = cost.shape[1]
    logp = torch.log_softmax(-cost, dim=1)
    g = gt.clamp(0, dnum - 1)
    lo = g.floor().long().clamp(max=dnum - 2)
    w_hi = g - lo.to(g.dtype)
    nll = -((1 - w_hi) * torch.gather(logp, 1, lo) + w_hi * torch.gather(logp, 1, lo + 1))
    return nll.mul(valid).sum() / valid.sum().clamp_min(1)


def step_losses(out: "StepOutputs", batch: VolumeBatch, peak_weight: float = 0.0,
                l1_cap: float = 0.0) -> list[Tensor]:
    """Per recurrent step: the mean over both views of L1 (truncated at ``l1_cap`` px if positive, see
    :func:`masked_l1`) + ``peak_weight`` x :func:`peak_loss`."""
    losses = []
    for k in range(len(out[0])):
        loss = 0.5 * (masked_l1(out[0][k], batch.gt_l, batch.valid_l, l1_cap)
                      + masked_l1(out[1][k], batch.gt_r, batch.valid_r, l1_cap))
        if peak_weight:
            loss = loss + peak_weight * 0.5 * (peak_loss(out[2][k], batch.gt_l, batch.valid_l)
                                               + peak_loss(out[3][k], batch.gt_r, batch.valid_r))
        losses.append(loss)
    return losses


def step_weights(steps: int, gamma: float = 1.0) -> Tensor:
    """Loss weight of each of ``steps`` recurrent steps: ``gamma ** (steps - t)``, normalised to sum 1."""
    w = torch.tensor([gamma ** (steps - t) for t in range(1, steps + 1)], dtype=torch.float64)
    return (w / w.sum()).float()


StepOutputs = tuple[tuple[Tensor, ...], tuple[Tensor, ...], tuple[Tensor, ...], tuple[Tensor, ...]]


class StepDisparities(torch.nn.Module):
    """The LRCR as a module returning only what the loss uses (every step's disparities and cost tensors of
    both views), so DistributedDataParallel can tell used from unused parameters (stage 1 never touches the
    recurrent ones)."""

    def __init__(self, lrcr: LRCR) -> None:
        super().__init__()
        self.lrcr = lrcr

    def forward(self, vol_l: Tensor, vol_r: Tensor, steps: int, ctx_l: Tensor | None = None,
                ctx_r: Tensor | None = None) -> StepOutputs:
        out: LRCROutput = self.lrcr(vol_l, vol_r, steps=steps, early_exit=-1.0, context_left=ctx_l,
                                    context_right=ctx_r)
        return tuple(out.disp_left), tuple(out.disp_right), tuple(out.costs_left), tuple(out.costs_right)


def training_preset(cfg: TrainConfig) -> Preset:
    """The preset being trained: the configured one with the run's name, LRCR overrides, variant and steps, at
    its own scale for every pair size (``small_images`` is an inference rule; see :func:`fine_training_preset`)."""
    if isinstance(cfg.preset, dict):
        preset = Preset.from_dict({"name": cfg.name, **cfg.preset}, source="<train config>")
    else:
        preset = resolve_model(str(cfg.preset))
    if preset.method != "lrcr":
        raise InputError(f"preset {preset.name!r} has method {preset.method!r}; LRCR training needs method lrcr")
    lrcr = {**preset.lrcr, **cfg.lrcr}
    if cfg.variant:
        lrcr["variant"] = cfg.variant
    lrcr["steps"] = cfg.steps  # the checkpoint's default number of steps is the one it was trained with
    variant = lrcr.get("variant", "full")
    description = f"{preset.description}; trained by lrcr_ros train ({cfg.stage}, variant {variant})"
    return replace(preset, name=cfg.name, description=description, lrcr=lrcr, weights=None, small_images={})


def make_samples(cfg: TrainConfig, preset: Preset, n: int, seed: int, rank: int = 0, loss_pixels: str = "all"):
    """Synthetic pairs with ground truth for both views, sized by the config, seeded per rank.

    ``loss_pixels="noc"`` narrows each view's labelled pixels to those visible in the other view.
    """
    from ..data.synthetic import generate_pair

    syn = synthetic_config(cfg, preset.max_disparity)
    base = seed * 7919 + rank * 1_000_000
    samples = (generate_pair(base + i, syn) for i in range(n))
    return (only_visible_labelled(s) for s in samples) if loss_pixels == "noc" else samples


def only_visible_labelled(sample: StereoSample) -> StereoSample:
    """The sample with its labelled pixels (both views) narrowed to those visible in the other view."""
    return replace(sample, valid=sample.visible_labelled("left"), valid_right=sample.visible_labelled("right"))


def volume_set(model: StereoModel, cfg: TrainConfig, preset: Preset, n: int, data_seed: int, rank: int,
               jitter: float, rng_seed: int, progress: bool, loss_pixels: str = "all") -> VolumeSet:
    """The volumes of ``n`` synthetic pairs, from ``cfg.cache_dir`` when a run with the same inputs made them."""
    key_fields = {"format": 1 if not preset.lrcr.get("context_channels") else 2, "n": n, "data_seed": data_seed, "rank": rank, "jitter": jitter, "rng": rng_seed,
                  "height": cfg.data.height, "width": cfg.data.width, "synthetic": cfg.data.synthetic,
                  **{k: getattr(preset, k) for k in ("cost_network", "cost_head", "max_disparity", "scale",
                                                      "aggregation", "pad_borders")},
                  **({"cross_aggregation": preset.cross_aggregation} if preset.cross_aggregation else {}),
                  **({"coarse_lrcr": preset.coarse_lrcr} if preset.coarse_lrcr else {}),
                  **({"loss_pixels": loss_pixels} if loss_pixels != "all" else {})}
    key = hashlib.sha1(json.dumps(key_fields, sort_keys=True, default=str).encode()).hexdigest()[:16]
    path = Path(cfg.cache_dir) / f"volumes_{key}.pt" if cfg.cache_dir else None
    if path is not None and path.is_file():
        return VolumeSet.load(path)
    data = VolumeSet.build(model, make_samples(cfg, preset, n, data_seed, rank, loss_pixels), jitter, rng_seed,
                           progress)
    if path is not None:
        data.save(path)
    return data


def real_pair_set(model: StereoModel, preset: Preset, spec: dict) -> VolumeSet | None:
    """The volumes of ``spec``'s real pairs, each at its own range, every pair ``repeats`` times (None if no
    pairs are configured)."""
    if not spec:
        return None
    folder = pair_folder(spec)
    if folder is None:
        raise InputError(f"data.real_pairs root {spec.get('root')} does not exist")
    repeats = int(spec.get("repeats", 1))
    items = []
    for i in range(len(folder)):
        sample = folder[i]
        ranged = preset.for_range(int(sample.max_disparity))
        items += volumes_of(model.at_geometry(ranged), [sample], 0.0, np.random.default_rng(0)) * repeats
    return VolumeSet(items)


def evaluate_volumes(lrcr: LRCR, data: VolumeSet, steps: int, batch_size: int = 4) -> dict[str, list[float]]:
    """EPE and bad-2 (working-resolution pixels, left view, labelled pixels) after each step, pooled."""
    was_training = lrcr.training
    lrcr.eval()
    sums = None
    with torch.no_grad():
        for start in range(0, len(data), batch_size):
            batch = data.batch(list(range(start, min(len(data), start + batch_size))))
            out = lrcr(batch.vol_l, batch.vol_r, steps=steps, early_exit=-1.0, context_left=batch.ctx_l,
                       context_right=batch.ctx_r)
            rows = []
            for d in out.disp_left:
                err = (d - batch.gt_l).abs()[batch.valid_l]
                rows.append((float(err.sum()), float((err > 2).sum()), int(err.numel())))
            sums = rows if sums is None else [tuple(a + b for a, b in zip(r, s)) for r, s in zip(rows, sums)]
    lrcr.train(was_training)
    assert sums is not None
    return {"epe": [s[0] / max(1, s[2]) for s in sums], "bad2": [100.0 * s[1] / max(1, s[2]) for s in sums]}


def real_validation(model: StereoModel, preset: Preset, steps: int) -> dict[str, float]:
    """Metrics on the Motorcycle pair through the full pipeline: monitoring only, never used for training."""
    from ..eval.metrics import disparity_metrics
    from ..pipeline import StereoPipeline
    import skimage.data

    left, right, gt = skimage.data.stereo_motorcycle()
    was_training = model.training
    model.eval()
    # a shallow copy: the pipeline sets its number format (precision auto) on its model, not on the one training
    pipe = StereoPipeline(preset, model.at_geometry(preset), device=str(next(model.parameters()).device))
    pipe.set_steps(steps)
    pipe.early_exit = None
    result = pipe(left, right, right_view=False)
    model.train(was_training)
    model.cost_net.eval()
    return disparity_metrics(result.disparity, gt, np.isfinite(gt))


def pair_folder(spec: dict) -> PairFolder | None:
    """The :class:`PairFolder` of a ``{root, names}`` setting (all its pairs without names), or None when the
    root does not exist."""
    from ..data.pairs import PairFolder

    root = Path(str(spec.get("root", "")))
    return PairFolder(root, list(spec.get("names") or []) or None) if root.is_dir() else None


def validation_folder(cfg: TrainConfig) -> PairFolder | None:
    """The :class:`PairFolder` of ``cfg.validation_pairs``, or None (not configured, or its root is absent)."""
    spec = cfg.validation_pairs or {}
    if not spec:
        return None
    folder = pair_folder(spec)
    if folder is None:
        print(f"warning: validation_pairs root {spec.get('root')} does not exist; no checkpoint is chosen on "
              "real pairs", flush=True)
    return folder


def pairs_validation(model: StereoModel, preset: Preset, steps: int, folder: PairFolder) -> float:
    """Geometric mean over domains of the headline errors on ``folder``'s pairs (as ``evaluate --dataset pairs``
    scores a row), each at its own range, through the full pipeline with ``steps`` recurrent steps (0: the
    refinement skipped)."""
    from ..eval.pairs import PairsRow
    from ..pipeline import StereoPipeline

    was_training = model.training
    model.eval()
    row = PairsRow(preset.name)
    domains = folder.domains()
    for i in range(len(folder)):
        sample = folder[i]
        ranged = preset.for_range(int(sample.max_disparity))
        # a shallow copy at the pair's range, with its own number format (the training model stays float32)
        pipe = StereoPipeline(ranged, model.at_geometry(ranged), device=str(next(model.parameters()).device))
        pipe.set_steps(steps)
        pipe.early_exit = None
        result = pipe(sample.left, sample.right, right_view=False)
        row.record(sample.name, domains[sample.name], result.disparity, sample.disparity, sample.valid,
                   result.timings["total"] / 1000.0)
    model.train(was_training)
    model.cost_net.eval()
    return row.domain_geometric_mean(domains)


def say(info: DistInfo, text: str) -> None:
    """Print ``text`` on the main rank only."""
    if info.is_main:
        print(text, flush=True)


@dataclass
class Trainee:
    """What a run trains: the model and its preset, the module the loss runs (DistributedDataParallel under
    torchrun), the trained parameters, their optimiser and its learning-rate schedule."""

    model: StereoModel
    preset: Preset
    net: torch.nn.Module
    params: list[Tensor]
    opt: torch.optim.Optimizer
    sched: torch.optim.lr_scheduler.StepLR

    @property
    def lr(self) -> float:
        return self.opt.param_groups[0]["lr"]


def training_device(cfg: TrainConfig, info: DistInfo) -> torch.device:
    """This rank's device: ``cfg.device``, or under CUDA the rank's own GPU."""
    return torch.device(cfg.device if not cfg.device.startswith("cuda") else f"cuda:{info.local_rank}")


def load_init_weights(lrcr: LRCR, path: str) -> None:
    """Start ``lrcr`` from the LRCR weights of checkpoint ``path`` (``init_from``, e.g. stage 1 for stage 2).

    The comparative branch may be absent on either side (stage 1 never uses it; ablations have none); a branch
    set up another way (comparative_init) starts as configured, not from the checkpoint's.
    """
    ckpt = read_checkpoint(path)
    state = ckpt["lrcr"]
    trained_init = (saved_lrcr_settings(ckpt) or {}).get("comparative_init", "random")
    if trained_init != lrcr.cfg.comparative_init:
        state = {k: v for k, v in state.items() if not k.startswith("comparative")}
    missing, unexpected = lrcr.load_state_dict(state, strict=False)
    if any(not k.startswith("comparative") for k in [*missing, *unexpected]):
        raise InputError(f"{path} does not match this LRCR (missing {missing}, unexpected {unexpected})")


def training_model(cfg: TrainConfig, preset: Preset, device: torch.device) -> StereoModel:
    """The model to train on ``device``: its cost network frozen, its LRCR from ``cfg.init_from`` when set."""
    model = StereoModel(preset).to(device)
    model.cost_net.requires_grad_(False)
    model.cost_net.eval()
    assert model.lrcr is not None
    if cfg.init_from:
        load_init_weights(model.lrcr, cfg.init_from)
    return model


def make_optimizer(cfg: TrainConfig, params: list[Tensor]) -> torch.optim.Optimizer:
    """SGD with momentum 0.9 (``optimizer: sgd``) or Adam, at ``cfg.lr`` with ``cfg.weight_decay``."""
    if cfg.optimizer == "sgd":
        return torch.optim.SGD(params, lr=cfg.lr, momentum=0.9, weight_decay=cfg.weight_decay)
    return torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay)


def make_trainee(cfg: TrainConfig, info: DistInfo, device: torch.device) -> Trainee:
    """The configured preset's model, wrapped for DistributedDataParallel under torchrun, with its optimiser
    and step schedule (``lr_step_epochs``, ``lr_gamma``)."""
    preset = training_preset(cfg)
    model = training_model(cfg, preset, device)
    assert model.lrcr is not None
    net: torch.nn.Module = StepDisparities(model.lrcr)
    if info.enabled:
        net = DistributedDataParallel(net, find_unused_parameters=True,
                                      device_ids=[info.local_rank] if device.type == "cuda" else None)
    params = [p for p in model.lrcr.parameters() if p.requires_grad]
    opt = make_optimizer(cfg, params)
    sched = torch.optim.lr_scheduler.StepLR(opt, cfg.lr_step_epochs or 10**9, cfg.lr_gamma)
    return Trainee(model, preset, net, params, opt, sched)


def resume_point(trainee: Trainee, path: Path, info: DistInfo, name: str) -> tuple[int, int]:
    """The epoch and iteration a run goes on from: (0, 0) for a new run; else those of ``path`` (resume.pt),
    whose LRCR weights, optimiser and schedule are loaded into ``trainee``."""
    if not path.exists():
        return 0, 0
    state = torch.load(path, map_location="cpu", weights_only=True)
    assert trainee.model.lrcr is not None
    trainee.model.lrcr.load_state_dict(state["lrcr"])
    trainee.opt.load_state_dict(state["optimizer"])
    trainee.sched.load_state_dict(state["scheduler"])
    epoch, iteration = int(state["epoch"]), int(state["iteration"])
    say(info, f"resuming {name} from epoch {epoch} (iteration {iteration})")
    return epoch, iteration


@dataclass
class TrainingData:
    """The training pairs of each data generation (``data.refresh_every`` epochs; one generation when 0), the
    configured real pairs appended to every generation."""

    cfg: TrainConfig
    trainee: Trainee
    info: DistInfo
    real: VolumeSet | None

    @classmethod
    def build(cls, cfg: TrainConfig, trainee: Trainee, info: DistInfo) -> "TrainingData":
        """The data of a run, its real pairs' volumes built (the synthetic ones come per generation)."""
        return cls(cfg, trainee, info, real_pair_set(trainee.model, trainee.preset, cfg.data.real_pairs))

    def refreshes_at(self, epoch: int, start_epoch: int) -> bool:
        """Whether ``epoch`` starts a new generation (the run's first epoch has its set already)."""
        every = self.cfg.data.refresh_every
        return bool(every) and epoch > start_epoch and epoch % every == 0

    def pairs_of(self, epoch: int, show_progress: bool) -> VolumeSet:
        """The pairs of ``epoch``'s generation: the same whether a run resumed or not."""
        cfg, info = self.cfg, self.info
        generation = epoch // cfg.data.refresh_every if cfg.data.refresh_every else 0
        per_rank = max(cfg.batch_size, cfg.data.train_samples // info.world_size)
        data = volume_set(self.trainee.model, cfg, self.trainee.preset, per_rank, cfg.data.seed + generation,
                          info.rank, cfg.data.vertical_jitter, cfg.seed + info.rank + generation, show_progress,
                          cfg.loss_pixels)
        return data if self.real is None else data.extend(self.real)

    def describe(self, pairs: VolumeSet, seconds: float) -> str:
        """One line: the training pairs per rank, how many of them are real, and how long their volumes took."""
        return (f"{self.cfg.name}: {len(pairs)} training pairs per rank x {self.info.world_size} rank(s) "
                f"({0 if self.real is None else len(self.real)} of them real), "
                f"volumes built in {seconds:.0f} s")


def validation_set(cfg: TrainConfig, trainee: Trainee) -> VolumeSet | None:
    """The synthetic validation pairs' volumes (``data.val_samples`` of them, seeded by ``data.val_seed``), or
    None without any."""
    if not cfg.data.val_samples:
        return None
    return volume_set(trainee.model, cfg, trainee.preset, cfg.data.val_samples, cfg.data.val_seed, 0, 0.0,
                      cfg.seed, False)


@dataclass
class TrainingRun:
    """One run in progress: its settings, rank, device, output folder, trainee, log (main rank), validation
    pairs (main rank, when configured), the iteration reached and the clock of the training loop."""

    cfg: TrainConfig
    info: DistInfo
    device: torch.device
    out_dir: Path
    trainee: Trainee
    log: CSVLog | None
    iteration: int = 0
    pairs: "PairsCheck | None" = None
    t0: float = 0.0

    def seconds(self) -> float:
        """Seconds since the training loop started."""
        return time.perf_counter() - self.t0


def start_run(cfg: TrainConfig, info: DistInfo) -> tuple[TrainingRun, int]:
    """The run set up (resumed from ``<output>/resume.pt`` when there is one; config.json and the log opened on
    the main rank) and the epoch it starts at."""
    device = training_device(cfg, info)
    out_dir = Path(cfg.output)
    out_dir.mkdir(parents=True, exist_ok=True)
    trainee = make_trainee(cfg, info, device)
    start_epoch, iteration = resume_point(trainee, out_dir / "resume.pt", info, cfg.name)
    if info.is_main:
        (out_dir / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2, default=str))
    log = CSVLog(out_dir / "log.csv", LOG_COLUMNS) if info.is_main else None
    return TrainingRun(cfg, info, device, out_dir, trainee, log, iteration), start_epoch


class PairsCheck:
    """Validation on real pairs (``validation_pairs``) choosing the checkpoint: a new best is saved as best.pt
    (loadable) with best.json saying when; best.json also keeps the score with the refinement skipped."""

    def __init__(self, folder: PairFolder, best_path: Path) -> None:
        self.folder = folder
        self.path = best_path
        self.best: dict | None = json.loads(best_path.read_text()) if best_path.is_file() else None

    def score_baseline(self, trainee: Trainee, name: str) -> None:
        """A new run's starting point: the score at ``--steps 0`` (the refinement skipped), no best yet."""
        base = pairs_validation(trainee.model, trainee.preset, 0, self.folder)
        print(f"{name}: validation pairs, the refinement skipped (--steps 0): {base:.3f}", flush=True)
        self.best = {"pairs_geo": float("inf"), "pairs_geo_steps0": base, "iteration": None}

    def validate(self, run: TrainingRun, epoch_no: int) -> dict:
        """Score the pairs (the log's pairs columns); a new best is saved as best.pt with best.json saying when."""
        assert self.best is not None
        cfg, t, iteration = run.cfg, run.trainee, run.iteration
        geo = pairs_validation(t.model, t.preset, cfg.steps, self.folder)
        row = {"pairs_geo": geo, "pairs_geo_steps0": self.best["pairs_geo_steps0"]}
        if geo < self.best["pairs_geo"]:
            self.best = {**self.best, "pairs_geo": geo, "iteration": iteration, "epoch": epoch_no}
            save_model(run.out_dir / "best.pt", t.model, t.preset, cfg, epoch_no, iteration)
            self.path.write_text(json.dumps(self.best, indent=2))
        print(f"{cfg.name} iteration {iteration}: validation pairs {geo:.3f} (best {self.best['pairs_geo']:.3f} "
              f"at {self.best['iteration']}; --steps 0: {self.best['pairs_geo_steps0']:.3f})", flush=True)
        return row


def pairs_check(run: TrainingRun) -> PairsCheck | None:
    """The main rank's validation on real pairs, scored once with the refinement skipped when no best.json
    says so yet; None on other ranks or without (present) validation pairs."""
    folder = validation_folder(run.cfg) if run.info.is_main else None
    if folder is None:
        return None
    check = PairsCheck(folder, run.out_dir / "best.json")
    if check.best is None:
        check.score_baseline(run.trainee, run.cfg.name)
    return check


def train_step(run: TrainingRun, batch: VolumeBatch) -> tuple[list[Tensor], Tensor]:
    """One optimiser step on ``batch``; returns each recurrent step's loss and their weighted sum."""
    cfg, t, device = run.cfg, run.trainee, run.device
    with torch.autocast(device_type="cuda", dtype=torch.bfloat16, enabled=cfg.amp and device.type == "cuda"):
        losses = step_losses(t.net(batch.vol_l, batch.vol_r, cfg.steps, *batch.context), batch,
                             cfg.peak_loss_weight, cfg.l1_cap)
        loss = (torch.stack(losses) * step_weights(len(losses), cfg.step_gamma).to(device)).sum()
    t.opt.zero_grad(set_to_none=True)
    loss.backward()
    if cfg.grad_clip:
        torch.nn.utils.clip_grad_norm_(t.params, cfg.grad_clip)
    t.opt.step()
    return losses, loss


def epoch_batches(run: TrainingRun, train_set: VolumeSet, epoch: int, rng: np.random.Generator,
                  progress: bool) -> Iterable[VolumeBatch]:
    """The epoch's shuffled batches, behind a progress bar on the main rank when ``progress``."""
    batches = list(train_set.batches(run.cfg.batch_size, rng))
    if not (progress and run.info.is_main):
        return batches
    from tqdm import tqdm

    return tqdm(batches, desc=f"{run.cfg.name} epoch {epoch + 1}/{run.cfg.epochs}", unit="batch", leave=False)


def log_iteration(run: TrainingRun, epoch_no: int, loss: float, losses: list[Tensor],
                  bar: Iterable[VolumeBatch]) -> None:
    """The iteration's log row and progress-bar loss, then the real pairs' validation when it is due
    (``val_every_iterations``) as a row of its own."""
    assert run.log is not None
    run.log.write({"iteration": run.iteration, "epoch": epoch_no, "lr": run.trainee.lr, "loss": loss,
                   "loss_first": float(losses[0].detach()), "loss_last": float(losses[-1].detach()),
                   "seconds": run.seconds()})
    if hasattr(bar, "set_postfix"):
        bar.set_postfix(loss=f"{loss:.3f}")
    every = run.cfg.val_every_iterations
    if run.pairs is not None and every and run.iteration % every == 0:
        run.log.write({"iteration": run.iteration, "epoch": epoch_no, "seconds": run.seconds(),
                       **run.pairs.validate(run, epoch_no)})
        run.trainee.net.train()


def train_epoch(run: TrainingRun, train_set: VolumeSet, epoch: int, rng: np.random.Generator,
                progress: bool) -> None:
    """One epoch's iterations over ``train_set`` (0-based ``epoch``), each logged on the main rank."""
    run.trainee.net.train()
    bar = epoch_batches(run, train_set, epoch, rng, progress)
    for batch in bar:
        losses, loss = train_step(run, batch.to(run.device))
        run.iteration += 1
        loss_v = mean_across_ranks(float(loss.detach()), run.info)
        if run.log is not None:
            log_iteration(run, epoch + 1, loss_v, losses, bar)


def epoch_validation(run: TrainingRun, val_set: VolumeSet, epoch_no: int) -> dict:
    """The epoch's validation columns: synthetic validation (last and first step), the Motorcycle pair
    (``real_validation``) and the real pairs when they are not validated every so many iterations."""
    cfg, t = run.cfg, run.trainee
    assert t.model.lrcr is not None
    val = evaluate_volumes(t.model.lrcr, val_set, cfg.steps)
    row = {"val_epe": val["epe"][-1], "val_bad2": val["bad2"][-1], "val_epe_first": val["epe"][0],
           "val_bad2_first": val["bad2"][0]}
    if cfg.real_validation:
        real = real_validation(t.model, t.preset, cfg.steps)
        row.update(real_epe=real["epe"], real_bad2=real["bad2"])
    if run.pairs is not None and not cfg.val_every_iterations:
        row.update(run.pairs.validate(run, epoch_no))
    return row


def end_epoch(run: TrainingRun, val_set: VolumeSet | None, epoch_no: int) -> None:
    """The main rank's end of epoch ``epoch_no`` (1-based): validation when due (``val_every``, and the last
    epoch), said and logged, then the checkpoints and curves when due (``checkpoint_every``, and the last)."""
    cfg, t = run.cfg, run.trainee
    assert run.log is not None
    row: dict = {"iteration": run.iteration, "epoch": epoch_no, "lr": t.lr, "seconds": run.seconds()}
    last_epoch = epoch_no == cfg.epochs
    if val_set is not None and (epoch_no % cfg.val_every == 0 or last_epoch):
        row.update(epoch_validation(run, val_set, epoch_no))
        print(f"{cfg.name} epoch {epoch_no}: " + ", ".join(
            f"{k} {v:.3f}" for k, v in row.items() if k.startswith(("val", "real"))), flush=True)
    run.log.write(row)
    if epoch_no % cfg.checkpoint_every == 0 or last_epoch:
        save_checkpoints(run.out_dir, t.model, t.preset, cfg, t.opt, t.sched, epoch_no, run.iteration)
        plot_curves(run.out_dir / "log.csv", run.out_dir / "curves.png", cfg.name)


def finish_run(run: TrainingRun) -> None:
    """Every rank's weights saved when the distributed test asks (``debug_dump_rank_weights``); the process
    group left."""
    if run.cfg.debug_dump_rank_weights:
        assert run.trainee.model.lrcr is not None
        torch.save(run.trainee.model.lrcr.state_dict(), run.out_dir / f"rank{run.info.rank}_weights.pt")
    shutdown_distributed(run.info)


def train_lrcr(cfg: TrainConfig, progress: bool = True) -> Path:
    """Run stage 1 or stage 2; returns the path of the final checkpoint (``<output>/last.pt``)."""
    info: DistInfo = init_distributed(cfg.device)
    seed_everything(cfg.seed)  # same initial weights on every rank
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    run, start_epoch = start_run(cfg, info)
    t_build = time.perf_counter()
    data = TrainingData.build(cfg, run.trainee, info)
    train_set = data.pairs_of(start_epoch, progress and info.is_main)
    val_set = validation_set(cfg, run.trainee) if info.is_main else None
    say(info, data.describe(train_set, time.perf_counter() - t_build))
    run.pairs = pairs_check(run)
    rng = np.random.default_rng(cfg.seed * 31 + info.rank + 7 * start_epoch)
    run.t0 = time.perf_counter()
    for epoch in range(start_epoch, cfg.epochs):
        if data.refreshes_at(epoch, start_epoch):
            train_set = data.pairs_of(epoch, False)
        train_epoch(run, train_set, epoch, rng, progress)
        run.trainee.sched.step()
        if info.is_main:
            end_epoch(run, val_set, epoch + 1)
    finish_run(run)
    return run.out_dir / "last.pt"


def save_model(path: Path, model: StereoModel, preset: Preset, cfg: TrainConfig, epoch: int, iteration: int
               ) -> None:
    """A loadable checkpoint: the preset, the cost network and the LRCR weights, and how they were trained."""
    assert model.lrcr is not None
    meta = {"epoch": epoch, "iteration": iteration, "stage": cfg.stage, "steps": cfg.steps,
            "seed": cfg.seed, "train_config": cfg.to_dict()}
    write_checkpoint(path, preset.to_dict(), model.cost_net.state_dict(), model.lrcr.state_dict(), meta)


def save_checkpoints(out_dir: Path, model: StereoModel, preset: Preset, cfg: TrainConfig, opt, sched,
                     epoch: int, iteration: int) -> None:
    """``last.pt`` (a loadable model, cost network included) and ``resume.pt`` (optimiser and schedule too)."""
    save_model(out_dir / "last.pt", model, preset, cfg, epoch, iteration)
    tmp = out_dir / "resume.pt.tmp"
    torch.save({"lrcr": model.lrcr.state_dict(), "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                "epoch": epoch, "iteration": iteration}, tmp)
    tmp.replace(out_dir / "resume.pt")

