"""Training the working-resolution LRCR (``stage: fine_lrcr``) on real pairs (and generated ones).

Every pair (the real ones, and ``synthetic_pairs`` generated ones when asked for) goes once through the
preset's chain up to what the working-resolution LRCR refines (cost volumes, the coarse read-out, the
left-right fill: :meth:`StereoPipeline.refinement_inputs`), at its own disparity range; with ``train_scales``
the real training pairs go through it again at each of those working scales.
Training then runs the LRCR on random strips of ``crop_rows`` rows of those inputs (both views, ``steps`` steps)
against the left ground truth at the working resolution; the loss at each step is a smooth L1 truncated at
``l1_cap`` pixels, later steps weighted more (``step_gamma``). With ``augment`` each strip is also turned upside
down and seen in a mirror (views swapped, the loss then on the right view), each at random half the time.
With ``error_weight`` the error map of each step is supervised too (binary cross-entropy against "off by more than
``error_threshold`` working px"), and the validation refills as the preset's ``error_refill`` says.
Every ``val_every_iterations`` the validation pairs are scored (each domain's headline error at the working
resolution, geometric mean over domains) and the best so far is kept as ``best.pt``; ``resume.pt`` (weights,
optimiser, iteration, random state) lets an interrupted run go on where it stopped.
"""
from __future__ import annotations

import json
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from ..checkpoint import write_checkpoint
from ..data.pairs import PairFolder, pair_range
from ..data.resize import ground_truth_at
from ..data.sample import StereoSample
from ..errors import InputError
from ..eval.pairs import geometric_mean, headline_error
from ..model.fine_lrcr import FineLRCR, FineLRCRConfig, FineView
from ..model.postprocess import PostProcessConfig, error_refill
from ..model.stereo_model import StereoModel, load_stereo_model
from ..presets import Preset, resolve_model
from .config import TrainConfig, synthetic_config
from .log import CSVLog
from .lrcr_trainer import pair_folder, seed_everything

LOG_COLUMNS = ["iteration", "loss", "val_geo", "val_geo_steps0", "seconds"]


@dataclass
class RefinementPair:
    """One pair's working-resolution LRCR inputs and the left ground truth at the working resolution (in working
    pixels; ``scale``: working / input resolution, to report errors in input pixels)."""

    name: str
    domain: str
    left: FineView
    right: FineView
    gt: Tensor  # (1, 1, H, W)
    valid: Tensor  # (1, 1, H, W) bool
    scale: float
    labelled_view: int = 0  # which view the ground truth belongs to: 0 left, 1 right (a mirrored pair)

    def _mapped(self, fn, views: tuple[FineView, FineView], labelled_view: int) -> "RefinementPair":
        mapped = [FineView(fn(v.disparity), fn(v.window), fn(v.centre), fn(v.image)) for v in views]
        return RefinementPair(self.name, self.domain, *mapped, fn(self.gt), fn(self.valid), self.scale, labelled_view)

    def rows(self, top: int, count: int) -> "RefinementPair":
        """The strip of rows ``top .. top + count - 1`` of every map."""
        return self._mapped(lambda t: t[..., top:top + count, :], (self.left, self.right), self.labelled_view)

    def upside_down(self) -> "RefinementPair":
        """Every map flipped top to bottom: a pair as valid as the original (rows stay epipolar lines)."""
        return self._mapped(lambda t: t.flip(-2), (self.left, self.right), self.labelled_view)

    def mirrored(self) -> "RefinementPair":
        """The pair seen in a mirror: flipped left to right, the views swapped (the mirrored right view is the new
        left one, with the same positive disparities); the ground truth then labels the new right view."""
        return self._mapped(lambda t: t.flip(-1), (self.right, self.left), 1 - self.labelled_view)

    def headline(self, disparity: Tensor) -> float:
        """The domain's headline error (percent, in input pixels) of a working-resolution left disparity."""
        valid = self.valid[0, 0].numpy()
        return headline_error(self.domain, disparity[0, 0].numpy() / self.scale, self.gt[0, 0].numpy() / self.scale,
                              valid)


# the input-resolution weighted median after upsampling: it acts after everything the run trains and validates
# (the validation scores the working-resolution output), so the trained preset has it off
INFERENCE_ONLY_POSTPROCESS = ("weighted_median", "weighted_median_edge", "weighted_median_radius",
                              "weighted_median_sigma_intensity", "weighted_median_sigma_space")


def fine_training_preset(cfg: TrainConfig) -> Preset:
    """The trained preset, with its working-resolution LRCR set to start from scratch (no weights file), at its
    own scale for every pair size (``small_images`` is an inference rule: the run captures, validates and its
    checkpoint runs bare at the preset's ``scale``), with the input-resolution weighted median off
    (:data:`INFERENCE_ONLY_POSTPROCESS`, also an inference rule)."""
    preset = resolve_model(cfg.preset) if isinstance(cfg.preset, str) else Preset.from_dict(dict(cfg.preset))
    if not preset.fine_lrcr:
        raise InputError(f"stage fine_lrcr trains a preset's fine_lrcr block; preset {preset.name!r} has none")
    postprocess = {**{k: v for k, v in preset.postprocess.items() if k not in INFERENCE_ONLY_POSTPROCESS},
                   "weighted_median": False}
    return replace(preset, fine_lrcr={**preset.fine_lrcr, "weights": None}, small_images={},
                   postprocess=postprocess)


def capture_pairs(model: StereoModel, samples: Iterable[tuple[StereoSample, str]]) -> list[RefinementPair]:
    """Each (pair, domain) through ``model``'s preset up to the working-resolution LRCR, at the pair's own
    range."""
    from ..pipeline import StereoPipeline

    preset = model.preset
    pairs = []
    for sample, domain in samples:
        ranged = preset.for_range(int(sample.max_disparity))
        left, right = StereoPipeline(ranged, model.at_geometry(ranged)).refinement_inputs(sample.left, sample.right)
        h, w = left.disparity.shape[-2:]
        scale = w / sample.left.shape[1]
        gt, valid = ground_truth_at(sample.disparity, sample.valid, (h, w), scale)
        pairs.append(RefinementPair(sample.name, domain, left, right,
                                    torch.from_numpy(gt.astype(np.float32))[None, None],
                                    torch.from_numpy(valid)[None, None], scale))
        print(f"  {sample.name}: {w}x{h} at range {ranged.max_disparity}", flush=True)
    return pairs


def folder_samples(folder: PairFolder) -> Iterator[tuple[StereoSample, str]]:
    """Each pair of ``folder`` with its domain."""
    domains = folder.domains()
    for i in range(len(folder)):
        sample = folder[i]
        yield sample, domains[sample.name]


def synthetic_samples(cfg: TrainConfig) -> Iterator[tuple[StereoSample, str]]:
    """``cfg.synthetic_pairs`` generated pairs (``data`` block's size and generator settings, seeds from
    ``data.seed``), each at the range its ground truth needs."""
    from ..data.synthetic import generate_pair

    synth = synthetic_config(cfg, 64)
    for k in range(cfg.synthetic_pairs):
        s = generate_pair(cfg.data.seed + k, synth)
        known = s.valid & np.isfinite(s.disparity)
        yield (StereoSample(left=s.left, right=s.right, disparity=np.where(known, s.disparity, 0).astype(np.float32),
                            valid=known, name=f"synthetic_{cfg.data.seed + k}",
                            max_disparity=pair_range(float(s.disparity[known].max()), s.left.shape[1])),
               "synthetic")


def strip_loss(outputs: list[tuple[Tensor, ...]], gt: Tensor, valid: Tensor, cap: float, gamma: float,
               view: int = 0, error_weight: float = 0.0, error_threshold: float = 2.0) -> Tensor:
    """Sum over steps of ``gamma ** (T - t)`` x the mean smooth L1 of view ``view``'s disparity (0 left, 1 right)
    over ``valid``, each pixel's loss truncated at ``cap`` (0: not truncated); with ``error_weight`` plus that
    weight x the mean binary cross-entropy of the view's error map against ``|D_t - gt| > error_threshold``."""
    mask = valid.to(gt.dtype)
    count = mask.sum().clamp(min=1.0)
    total = gt.new_zeros(())
    steps = len(outputs)
    for t, step in enumerate(outputs, start=1):
        per_pixel = F.smooth_l1_loss(step[view], gt, reduction="none")
        if cap > 0:
            per_pixel = per_pixel.clamp(max=cap)
        loss = (per_pixel * mask).sum() / count
        if error_weight > 0:
            wrong = ((step[view].detach() - gt).abs() > error_threshold).to(gt.dtype)
            bce = F.binary_cross_entropy(step[2 + view].clamp(1e-6, 1 - 1e-6), wrong, reduction="none")
            loss = loss + error_weight * (bce * mask).sum() / count
        total = total + gamma ** (steps - t) * loss
    return total


@torch.no_grad()
def validation_score(model: FineLRCR, pairs: list[RefinementPair], steps: int,
                     fill: PostProcessConfig | None = None) -> float:
    """Geometric mean over domains of the headline errors after ``steps`` steps (0: the inputs as they are);
    with ``fill`` (``error_refill`` > 0) the last step's output refilled where its error map exceeds it, as the
    pipeline does."""
    was_training = model.training
    model.eval()
    by_domain: dict[str, list[float]] = {}
    for p in pairs:
        if steps:
            last = model(p.left, p.right, steps)[-1]
            disp = last[0] if fill is None else error_refill(last[0], last[2], "left", p.left.image[0, 0].numpy(), fill)
        else:
            disp = p.left.disparity
        by_domain.setdefault(p.domain, []).append(p.headline(disp))
    model.train(was_training)
    return geometric_mean([float(np.mean(v)) for v in by_domain.values()])


def fine_config(preset: Preset) -> FineLRCRConfig:
    return FineLRCRConfig.from_dict(preset.fine_lrcr)


def save_fine_checkpoint(path: Path, preset: Preset, model: FineLRCR, meta: dict) -> None:
    """A checkpoint that holds only the working-resolution LRCR's weights (what ``fine_lrcr.weights`` names)."""
    write_checkpoint(path, preset.to_dict(), None, None, meta, extra={"fine_lrcr": model.state_dict()})


def random_strip(pairs: list[RefinementPair], cfg: TrainConfig, downsample: int,
                 rng: np.random.Generator) -> RefinementPair:
    """A random strip of ``cfg.crop_rows`` rows (starting on the recurrence's grid) of a random pair, turned
    upside down and mirrored at random with ``cfg.augment``."""
    pair = pairs[int(rng.integers(len(pairs)))]
    height = pair.gt.shape[-2]
    rows = min(cfg.crop_rows, height - height % downsample)
    top = int(rng.integers(0, (height - rows) // downsample + 1)) * downsample
    strip = pair.rows(top, rows)
    if cfg.augment:
        strip = strip.upside_down() if rng.random() < 0.5 else strip
        strip = strip.mirrored() if rng.random() < 0.5 else strip
    return strip


@dataclass
class FineRun:
    """What a run carries between iterations and across a resume."""

    model: FineLRCR
    opt: torch.optim.Optimizer
    rng: np.random.Generator
    iteration: int = 0
    best: float = float("inf")
    seconds: float = 0.0

    def save(self, path: Path) -> None:
        torch.save({"model": self.model.state_dict(), "optimizer": self.opt.state_dict(),
                    "rng": self.rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
                    "iteration": self.iteration, "best": self.best, "seconds": self.seconds}, path)

    def load(self, path: Path) -> None:
        state = torch.load(path, map_location="cpu", weights_only=True)
        self.model.load_state_dict(state["model"])
        self.opt.load_state_dict(state["optimizer"])
        self.rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
        self.iteration, self.best, self.seconds = int(state["iteration"]), float(state["best"]), float(state["seconds"])


def train_fine_lrcr(cfg: TrainConfig) -> Path:
    """Run (or resume) a ``fine_lrcr`` stage; returns the best checkpoint's path."""
    if cfg.iterations < 1 or cfg.val_every_iterations < 1:
        raise InputError("stage fine_lrcr needs iterations >= 1 and val_every_iterations >= 1")
    if cfg.threads:
        torch.set_num_threads(int(cfg.threads))
    preset = fine_training_preset(cfg)
    fcfg = fine_config(preset)
    if cfg.error_weight > 0 and fcfg.variant != "full":
        raise InputError(f"error_weight supervises the learned error map, which variant {fcfg.variant!r} has not")
    if cfg.crop_rows % fcfg.downsample:
        raise InputError(f"crop_rows {cfg.crop_rows} must be a multiple of fine_lrcr.downsample {fcfg.downsample}")
    specs = (cfg.data.real_pairs or {}, cfg.validation_pairs or {})
    train_folder, val_folder = (pair_folder(spec) if spec.get("root") else None for spec in specs)
    if train_folder is None or val_folder is None:
        raise InputError("stage fine_lrcr needs data.real_pairs and validation_pairs with roots that exist")
    out = Path(cfg.output)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2, default=str))
    seed_everything(cfg.seed)
    print("capturing the training pairs' inputs", flush=True)
    chain = load_stereo_model(preset)
    real = list(folder_samples(train_folder)) if cfg.train_scales else folder_samples(train_folder)
    train = capture_pairs(chain, real)
    for scale in cfg.train_scales:  # the same pairs, read once, at other working scales
        print(f"capturing the training pairs' inputs at scale {scale}", flush=True)
        train += capture_pairs(load_stereo_model(replace(preset, scale=float(scale))), real)
    if cfg.synthetic_pairs:
        train += capture_pairs(chain, synthetic_samples(cfg))
    print("capturing the validation pairs' inputs", flush=True)
    val = capture_pairs(chain, folder_samples(val_folder))
    model = FineLRCR(fcfg)
    run = FineRun(model, torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay),
                  np.random.default_rng(cfg.seed))
    resume = out / "resume.pt"
    if resume.is_file():
        run.load(resume)
        print(f"resumed at iteration {run.iteration} (best {run.best:.3f})", flush=True)
    log = CSVLog(out / "log.csv", LOG_COLUMNS)
    log.drop_after(run.iteration)  # rows logged after the resume state was saved are redone
    fill = PostProcessConfig.from_dict(preset.postprocess)  # the validation refills as the pipeline does
    baseline = validation_score(model, val, 0)
    if run.iteration == 0:
        log.write({"iteration": 0, "val_geo": validation_score(model, val, cfg.steps, fill),
                   "val_geo_steps0": baseline})
    print(f"validation pairs, steps 0: {baseline:.3f}", flush=True)
    model.train()
    t0, losses = time.time() - run.seconds, []
    while run.iteration < cfg.iterations:
        strip = random_strip(train, cfg, fcfg.downsample, run.rng)
        if int(strip.valid.sum()) < 100:
            continue
        loss = strip_loss(model(strip.left, strip.right, cfg.steps), strip.gt, strip.valid, cfg.l1_cap,
                          cfg.step_gamma, strip.labelled_view, cfg.error_weight, cfg.error_threshold)
        run.opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
        run.opt.step()
        losses.append(float(loss.detach()))
        run.iteration += 1
        it, row = run.iteration, {}
        if it % cfg.val_every_iterations == 0 or it == cfg.iterations:
            score = validation_score(model, val, cfg.steps, fill)
            row = {"val_geo": score, "val_geo_steps0": baseline}
            if score < run.best:
                run.best = score
                save_fine_checkpoint(out / "best.pt", preset, model,
                                     {"stage": "fine_lrcr", "iteration": it, "seed": cfg.seed, "steps": cfg.steps,
                                      **row, "train_config": cfg.to_dict()})
                (out / "best.json").write_text(json.dumps({"iteration": it, **row}, indent=2))
            run.seconds = time.time() - t0
            run.save(resume)
            print(f"it {it} {run.seconds:.0f}s loss {np.mean(losses[-cfg.val_every_iterations:]):.3f} "
                  f"validation {score:.3f} (steps 0 {baseline:.3f}, best {run.best:.3f})", flush=True)
        if it % 25 == 0 or row:
            log.write({"iteration": it, "loss": float(np.mean(losses[-25:])), "seconds": time.time() - t0, **row})
    return out / "best.pt"
