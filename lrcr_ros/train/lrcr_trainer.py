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
from dataclasses import replace
from pathlib import Path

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
    """The preset being trained: the configured one with the run's name, LRCR overrides, variant and steps."""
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
    return replace(preset, name=cfg.name, description=description, lrcr=lrcr, weights=None)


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
        items += volumes_of(model.at_range(ranged), [sample], 0.0, np.random.default_rng(0)) * repeats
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
    pipe = StereoPipeline(preset, model, device=str(next(model.parameters()).device))
    pipe.set_steps(steps)
    pipe.early_exit = None
    result = pipe(left, right, right_view=False)
    model.train(was_training)
    model.cost_net.eval()
    return disparity_metrics(result.disparity, gt, np.isfinite(gt))


def pair_folder(spec: dict):
    """The :class:`PairFolder` of a ``{root, names}`` setting (all its pairs without names), or None when the
    root does not exist."""
    from ..data.pairs import PairFolder

    root = Path(str(spec.get("root", "")))
    return PairFolder(root, list(spec.get("names") or []) or None) if root.is_dir() else None


def validation_folder(cfg: TrainConfig):
    """The :class:`PairFolder` of ``cfg.validation_pairs``, or None (not configured, or its root is absent)."""
    spec = cfg.validation_pairs or {}
    if not spec:
        return None
    folder = pair_folder(spec)
    if folder is None:
        print(f"warning: validation_pairs root {spec.get('root')} does not exist; no checkpoint is chosen on "
              "real pairs", flush=True)
    return folder


def pairs_validation(model: StereoModel, preset: Preset, steps: int, folder) -> float:
    """Geometric mean over domains of the headline errors on ``folder``'s pairs, each at its own range, through
    the full pipeline with ``steps`` recurrent steps (0: the refinement skipped)."""
    from ..eval.pairs import geometric_mean, headline_error
    from ..pipeline import StereoPipeline

    was_training = model.training
    model.eval()
    per_domain: dict[str, list[float]] = {}
    for i in range(len(folder)):
        sample = folder[i]
        ranged = preset.for_range(int(sample.max_disparity))
        pipe = StereoPipeline(ranged, model.at_range(ranged), device=str(next(model.parameters()).device))
        pipe.set_steps(steps)
        pipe.early_exit = None
        pred = pipe(sample.left, sample.right, right_view=False).disparity
        per_domain.setdefault(folder.domain(i), []).append(
            headline_error(folder.domain(i), pred, sample.disparity, sample.valid))
    model.train(was_training)
    model.cost_net.eval()
    return geometric_mean([float(np.mean(v)) for v in per_domain.values()])


def train_lrcr(cfg: TrainConfig, progress: bool = True) -> Path:
    """Run stage 1 or stage 2; returns the path of the final checkpoint (``<output>/last.pt``)."""
    info: DistInfo = init_distributed(cfg.device)
    seed_everything(cfg.seed)  # same initial weights on every rank
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    device = torch.device(cfg.device if not cfg.device.startswith("cuda") else f"cuda:{info.local_rank}")
    out_dir = Path(cfg.output)
    out_dir.mkdir(parents=True, exist_ok=True)
    preset = training_preset(cfg)
    model = StereoModel(preset).to(device)
    model.cost_net.requires_grad_(False)
    model.cost_net.eval()
    assert model.lrcr is not None
    if cfg.init_from:
        ckpt = read_checkpoint(cfg.init_from)
        # the comparative branch may be absent on either side (stage 1 never uses it; ablations have none);
        # a branch set up another way (comparative_init) starts as configured, not from the checkpoint's
        state = ckpt["lrcr"]
        trained_init = (saved_lrcr_settings(ckpt) or {}).get("comparative_init", "random")
        if trained_init != model.lrcr.cfg.comparative_init:
            state = {k: v for k, v in state.items() if not k.startswith("comparative")}
        missing, unexpected = model.lrcr.load_state_dict(state, strict=False)
        if any(not k.startswith("comparative") for k in [*missing, *unexpected]):
            raise InputError(f"{cfg.init_from} does not match this LRCR (missing {missing}, unexpected {unexpected})")
    lrcr: torch.nn.Module = StepDisparities(model.lrcr)
    if info.enabled:
        lrcr = DistributedDataParallel(lrcr, find_unused_parameters=True,
                                       device_ids=[info.local_rank] if device.type == "cuda" else None)
    params = [p for p in model.lrcr.parameters() if p.requires_grad]
    opt: torch.optim.Optimizer
    if cfg.optimizer == "sgd":
        opt = torch.optim.SGD(params, lr=cfg.lr, momentum=0.9, weight_decay=cfg.weight_decay)
    else:
        opt = torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.StepLR(opt, cfg.lr_step_epochs or 10**9, cfg.lr_gamma)
    start_epoch, iteration = 0, 0
    resume_path = out_dir / "resume.pt"
    if resume_path.exists():
        state = torch.load(resume_path, map_location="cpu", weights_only=True)
        model.lrcr.load_state_dict(state["lrcr"])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        start_epoch, iteration = int(state["epoch"]), int(state["iteration"])
        if info.is_main:
            print(f"resuming {cfg.name} from epoch {start_epoch} (iteration {iteration})", flush=True)
    if info.is_main:
        (out_dir / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2, default=str))
    log = CSVLog(out_dir / "log.csv", LOG_COLUMNS) if info.is_main else None

    per_rank = max(cfg.batch_size, cfg.data.train_samples // info.world_size)
    t_build = time.perf_counter()

    def training_set(generation: int, show_progress: bool) -> VolumeSet:
        """The pairs of one data generation (``refresh_every``): the same whether a run resumed or not."""
        return volume_set(model, cfg, preset, per_rank, cfg.data.seed + generation, info.rank,
                          cfg.data.vertical_jitter, cfg.seed + info.rank + generation, show_progress,
                          cfg.loss_pixels)

    real_set = real_pair_set(model, preset, cfg.data.real_pairs)

    def with_real(data: VolumeSet) -> VolumeSet:
        return data if real_set is None else data.extend(real_set)

    train_set = with_real(training_set(start_epoch // cfg.data.refresh_every if cfg.data.refresh_every else 0,
                                       progress and info.is_main))
    val_set = volume_set(model, cfg, preset, cfg.data.val_samples, cfg.data.val_seed, 0, 0.0, cfg.seed,
                         False) if info.is_main and cfg.data.val_samples else None
    if info.is_main:
        print(f"{cfg.name}: {len(train_set)} training pairs per rank x {info.world_size} rank(s) "
              f"({0 if real_set is None else len(real_set)} of them real), "
              f"volumes built in {time.perf_counter() - t_build:.0f} s", flush=True)
    pairs = validation_folder(cfg) if info.is_main else None
    best_path = out_dir / "best.json"
    best = json.loads(best_path.read_text()) if best_path.is_file() else None
    if pairs is not None and best is None:
        base = pairs_validation(model, preset, 0, pairs)
        print(f"{cfg.name}: validation pairs, the refinement skipped (--steps 0): {base:.3f}", flush=True)
        best = {"pairs_geo": float("inf"), "pairs_geo_steps0": base, "iteration": None}

    def validate_on_pairs(epoch_no: int) -> dict:
        """Score the pairs; a new best is saved as best.pt (loadable) with best.json saying when."""
        nonlocal best
        geo = pairs_validation(model, preset, cfg.steps, pairs)
        row = {"pairs_geo": geo, "pairs_geo_steps0": best["pairs_geo_steps0"]}
        if geo < best["pairs_geo"]:
            best = {**best, "pairs_geo": geo, "iteration": iteration, "epoch": epoch_no}
            save_model(out_dir / "best.pt", model, preset, cfg, epoch_no, iteration)
            best_path.write_text(json.dumps(best, indent=2))
        print(f"{cfg.name} iteration {iteration}: validation pairs {geo:.3f} (best {best['pairs_geo']:.3f} at "
              f"{best['iteration']}; --steps 0: {best['pairs_geo_steps0']:.3f})", flush=True)
        return row

    rng = np.random.default_rng(cfg.seed * 31 + info.rank + 7 * start_epoch)
    steps = cfg.steps
    use_amp = cfg.amp and device.type == "cuda"
    t0 = time.perf_counter()
    for epoch in range(start_epoch, cfg.epochs):
        if cfg.data.refresh_every and epoch > start_epoch and epoch % cfg.data.refresh_every == 0:
            train_set = with_real(training_set(epoch // cfg.data.refresh_every, False))
        lrcr.train()
        batches = list(train_set.batches(cfg.batch_size, rng))
        bar = batches
        if progress and info.is_main:
            from tqdm import tqdm

            bar = tqdm(batches, desc=f"{cfg.name} epoch {epoch + 1}/{cfg.epochs}", unit="batch", leave=False)
        for batch in bar:
            batch = batch.to(device)
            with torch.autocast(device_type="cuda", dtype=torch.bfloat16, enabled=use_amp):
                losses = step_losses(lrcr(batch.vol_l, batch.vol_r, steps, *batch.context), batch,
                                     cfg.peak_loss_weight, cfg.l1_cap)
                loss = (torch.stack(losses) * step_weights(len(losses), cfg.step_gamma).to(device)).sum()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.grad_clip:
                torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip)
            opt.step()
            iteration += 1
            loss_v = mean_across_ranks(float(loss.detach()), info)
            if log is not None:
                log.write({"iteration": iteration, "epoch": epoch + 1, "lr": opt.param_groups[0]["lr"],
                           "loss": loss_v, "loss_first": float(losses[0].detach()), "loss_last": float(losses[-1].detach()),
                           "seconds": time.perf_counter() - t0})
                if hasattr(bar, "set_postfix"):
                    bar.set_postfix(loss=f"{loss_v:.3f}")
                if pairs is not None and cfg.val_every_iterations and iteration % cfg.val_every_iterations == 0:
                    log.write({"iteration": iteration, "epoch": epoch + 1, "seconds": time.perf_counter() - t0,
                               **validate_on_pairs(epoch + 1)})
                    lrcr.train()
        sched.step()
        if info.is_main:
            row: dict = {"iteration": iteration, "epoch": epoch + 1, "lr": opt.param_groups[0]["lr"],
                         "seconds": time.perf_counter() - t0}
            last_epoch = epoch + 1 == cfg.epochs
            if val_set is not None and ((epoch + 1) % cfg.val_every == 0 or last_epoch):
                val = evaluate_volumes(model.lrcr, val_set, steps)
                row.update(val_epe=val["epe"][-1], val_bad2=val["bad2"][-1], val_epe_first=val["epe"][0],
                           val_bad2_first=val["bad2"][0])
                if cfg.real_validation:
                    real = real_validation(model, preset, steps)
                    row.update(real_epe=real["epe"], real_bad2=real["bad2"])
                if pairs is not None and not cfg.val_every_iterations:
                    row.update(validate_on_pairs(epoch + 1))
                print(f"{cfg.name} epoch {epoch + 1}: " + ", ".join(
                    f"{k} {v:.3f}" for k, v in row.items() if k.startswith(("val", "real"))), flush=True)
            assert log is not None
            log.write(row)
            if (epoch + 1) % cfg.checkpoint_every == 0 or last_epoch:
                save_checkpoints(out_dir, model, preset, cfg, opt, sched, epoch + 1, iteration)
                plot_curves(out_dir / "log.csv", out_dir / "curves.png", cfg.name)
    if cfg.debug_dump_rank_weights:
        torch.save(model.lrcr.state_dict(), out_dir / f"rank{info.rank}_weights.pt")
    shutdown_distributed(info)
    return out_dir / "last.pt"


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

