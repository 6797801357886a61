"""Distil the MC-CNN fast tower into a narrower one (``stage: distil_tower``).

The student keeps the teacher's layout and its 64 feature channels (so the LRCR, trained on the teacher's
features as its context, and every cost volume take it as they are) and narrows the first four convolutions
to ``distil.hidden_channels``. It starts from the teacher pruned: each hidden layer keeps the channels of most
activation energy on the training crops, and the last layer the teacher's weights from those channels. It
then learns, on random crops of real pairs' images at random working scales (no ground truth is used), to give

* the teacher's L2-normalised features (squared distance per pixel), and
* the teacher's similarity volume along the rows (cosine of the left pixel with the right one ``d`` px to its
  left, ``d < distil.levels``): squared error of every similarity, plus the divergence of the softmax over
  ``d`` at ``distil.temperature`` (the ranking near the best match, which the read-out depends on).

Every ``val_every_iterations`` the validation pairs' images score the student at ``distil.val_scale``: the
mean squared similarity error (which chooses ``best.pt``) and the share of pixels whose best match (winner
over the ``levels``) is the teacher's. Checkpoints hold the student as ``cost_net`` (what a preset's
``cost_network.weights`` loads); ``resume.pt`` the optimiser and the random state.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..checkpoint import write_checkpoint
from ..errors import InputError
from ..model.cost_net import CostNetSpec, MatchingCostNet, load_pretrained_mccnn
from ..pipeline import working_images
from ..presets import resolve_model
from .config import TrainConfig
from .log import CSVLog
from .lrcr_trainer import pair_folder, seed_everything

LOG_COLUMNS = ["iteration", "loss", "seconds", "val_similarity_mse", "val_winner_agreement"]


@dataclass(frozen=True)
class DistilConfig:
    """``distil:`` settings of a ``distil_tower`` run."""

    hidden_channels: int = 32
    crop_width: int = 224  # columns of the similarity volume's left pixels (plus ``levels`` - 1 for the right)
    levels: int = 64  # disparities of the similarity volume, at the working scale
    scales: tuple[float, float] = (0.3, 1.0)  # working scales drawn log-uniformly
    temperature: float = 0.05
    feature_weight: float = 1.0
    similarity_weight: float = 10.0
    kl_weight: float = 0.1
    gain_jitter: float = 0.2  # |log| of a random contrast gain of both views
    view_gain_jitter: float = 0.05  # |log| of a further gain of the right view alone
    val_scale: float = 0.5
    max_lr: float = 1e-3  # one-cycle schedule over ``iterations``

    @staticmethod
    def from_dict(d: dict[str, Any]) -> "DistilConfig":
        unknown = sorted(set(d) - set(DistilConfig.__dataclass_fields__))
        if unknown:
            raise InputError(f"unknown distil settings: {', '.join(unknown)}")
        cfg = DistilConfig(**{**d, **({"scales": tuple(d["scales"])} if "scales" in d else {})})
        lo, hi = cfg.scales
        if not (0.05 <= lo <= hi <= 1.0) or cfg.hidden_channels < 1 or cfg.levels < 2 or cfg.temperature <= 0:
            raise InputError(f"distil: scales must be 0.05 <= lo <= hi <= 1, hidden_channels >= 1, levels >= 2 "
                             f"and temperature > 0, not {d}")
        return cfg


def one_cycle_lr(iteration: int, total: int, max_lr: float, warmup: float = 0.05) -> float:
    """The learning rate of step ``iteration`` (0-based) of ``total``: cosine from max_lr / 25 up to max_lr
    over the first ``warmup`` of the steps, then cosine down to max_lr / 25e4 (torch's OneCycleLR shape, as a
    function of the step, so that a resumed or extended run follows it)."""
    rise = max(1.0, warmup * total - 1)
    low, end = max_lr / 25, max_lr / 25e4
    if iteration <= rise:
        return low + (max_lr - low) * (1 - math.cos(math.pi * iteration / rise)) / 2
    frac = min(1.0, (iteration - rise) / max(1.0, total - 1 - rise))
    return end + (max_lr - end) * (1 + math.cos(math.pi * frac)) / 2


def normalised_features(tower: nn.Module, image: Tensor) -> Tensor:
    """(B, 1, H, W) standardised image -> (B, C, H - 10, W - 10) L2-normalised features (no padding)."""
    return F.normalize(tower(image), p=2, dim=1)


def similarity_volume(left: Tensor, right: Tensor, levels: int) -> Tensor:
    """(B, C, H, W) features of both views -> (B, levels, H, W - levels + 1): ``out[:, d, y, j]`` is the dot
    product of left pixel ``x = j + levels - 1`` with right pixel ``x - d`` (every left pixel that has all
    ``levels`` partners)."""
    w = left.shape[-1]
    if w < levels:
        raise ValueError(f"features {w} px wide have no pixel with {levels} partners")
    lead = left[..., levels - 1:]
    return torch.stack([(lead * right[..., levels - 1 - d:w - d]).sum(1) for d in range(levels)], 1)


def distil_loss(student: tuple[Tensor, Tensor], teacher: tuple[Tensor, Tensor], cfg: DistilConfig) -> Tensor:
    """The student's loss on one crop pair, from both views' normalised features (see the module's text)."""
    feature = sum((s - t).pow(2).sum(1).mean() for s, t in zip(student, teacher)) / 2
    s_vol = similarity_volume(*student, cfg.levels)
    t_vol = similarity_volume(*teacher, cfg.levels)
    mse = (s_vol - t_vol).pow(2).mean()
    log_t = F.log_softmax(t_vol / cfg.temperature, 1)
    kl = (log_t.exp() * (log_t - F.log_softmax(s_vol / cfg.temperature, 1))).sum(1).mean()
    return cfg.feature_weight * feature + cfg.similarity_weight * mse + cfg.kl_weight * kl


def student_net(hidden: int, channels: int = 64) -> MatchingCostNet:
    """An MC-CNN fast layout with ``channels`` feature channels and ``hidden`` in its first four convolutions."""
    return MatchingCostNet(CostNetSpec(kind="mccnn_fast", channels=channels, hidden_channels=hidden))


def tower_convs(net: MatchingCostNet) -> list[nn.Conv2d]:
    return [m for m in net.features_net.conv_blocks if isinstance(m, nn.Conv2d)]


@torch.no_grad()
def pruned_student(teacher: MatchingCostNet, hidden: int, images: list[Tensor]) -> MatchingCostNet:
    """The student initialised from ``teacher``: each hidden layer keeps its ``hidden`` channels of most
    activation energy (mean squared ReLU output over ``images``, (N, 1, H, W) standardised crops) and their
    weights from the channels kept before; the last layer keeps all outputs."""
    student = student_net(hidden, teacher.spec.channels)
    t_convs, s_convs = tower_convs(teacher), tower_convs(student)
    kept = torch.arange(1)
    acts = images
    for i, (t, s) in enumerate(zip(t_convs, s_convs)):
        if i == len(t_convs) - 1:
            s.weight.copy_(t.weight[:, kept])
            s.bias.copy_(t.bias)
            break
        acts = [F.relu(t(a)) for a in acts]
        energy = sum(a.pow(2).mean((0, 2, 3)) for a in acts)
        top = torch.argsort(energy, descending=True)[:hidden]
        s.weight.copy_(t.weight[top][:, kept])
        s.bias.copy_(t.bias[top])
        kept = top
    return student


@dataclass
class CropSource:
    """Random crops of a set of image pairs at random working scales."""

    pairs: list[tuple[np.ndarray, np.ndarray]]
    cfg: DistilConfig
    rows: int
    rng: np.random.Generator

    def crop(self) -> tuple[Tensor, Tensor]:
        """(1, 1, rows + 10, width + levels + 9) crops of both views (smaller where the image is), mirrored
        (views swapped) and upside down at random, with random contrast gains."""
        rng, cfg = self.rng, self.cfg
        index = int(rng.integers(len(self.pairs)))
        h, w = self.pairs[index][0].shape[:2]
        width = cfg.crop_width + cfg.levels - 1 + 10
        lo, hi = cfg.scales
        scale = math.exp(rng.uniform(math.log(lo), math.log(hi)))
        scale = min(1.0, max(scale, (width + 2) / w, (self.rows + 12) / h))
        left, right = working_images(*self.pairs[index], scale)[:2]
        hh, ww = left.shape
        ch, cw = min(hh, self.rows + 10), min(ww, width)
        y, x = int(rng.integers(0, hh - ch + 1)), int(rng.integers(0, ww - cw + 1))
        a, b = left[y:y + ch, x:x + cw], right[y:y + ch, x:x + cw]
        if rng.random() < 0.5:
            a, b = b[:, ::-1], a[:, ::-1]
        if rng.random() < 0.5:
            a, b = a[::-1], b[::-1]
        gain = math.exp(rng.uniform(-cfg.gain_jitter, cfg.gain_jitter))
        gain_r = gain * math.exp(rng.uniform(-cfg.view_gain_jitter, cfg.view_gain_jitter))
        as_tensor = lambda m, g: torch.from_numpy(np.ascontiguousarray(m) * np.float32(g))[None, None]  # noqa: E731
        return as_tensor(a, gain), as_tensor(b, gain_r)


def read_pairs(spec: dict) -> list[tuple[np.ndarray, np.ndarray]]:
    folder = pair_folder(spec) if spec.get("root") else None
    if folder is None:
        raise InputError("stage distil_tower needs data.real_pairs and validation_pairs with roots that exist")
    return [(s.left, s.right) for s in (folder[i] for i in range(len(folder)))]


ValidationTarget = tuple[Tensor, Tensor, Tensor]  # both views at val_scale, the teacher's similarity volume


@torch.no_grad()
def validation_targets(teacher: MatchingCostNet, pairs: list[tuple[np.ndarray, np.ndarray]],
                       cfg: DistilConfig) -> list[ValidationTarget]:
    """Each validation pair's views at ``cfg.val_scale`` and the teacher's similarity volume of them, computed
    once for all the run's validations."""
    targets = []
    for left, right in pairs:
        gl, gr = working_images(left, right, cfg.val_scale)[:2]
        a, b = torch.from_numpy(gl)[None, None], torch.from_numpy(gr)[None, None]
        targets.append((a, b, similarity_volume(normalised_features(teacher.features_net, a),
                                                normalised_features(teacher.features_net, b), cfg.levels)))
    return targets


@torch.no_grad()
def validation(student: MatchingCostNet, targets: list[ValidationTarget], cfg: DistilConfig) -> tuple[float, float]:
    """(mean squared similarity error, share of pixels with the teacher's winner) over the validation pairs
    whole."""
    mse, agree, count = 0.0, 0.0, 0
    for a, b, t_vol in targets:
        s_vol = similarity_volume(normalised_features(student.features_net, a),
                                  normalised_features(student.features_net, b), cfg.levels)
        mse += float((s_vol - t_vol).pow(2).mean())
        agree += float((s_vol.argmax(1) == t_vol.argmax(1)).float().sum())
        count += t_vol[:, 0].numel()
    return mse / len(targets), agree / count


def student_preset(student: MatchingCostNet) -> dict[str, Any]:
    """The preset a student's checkpoint embeds: the ``mccnn_wta`` baseline on the student's tower, so that
    ``--model FILE.pt`` runs the tower alone (its raw winners); presets load the tower by ``cost_network.weights``."""
    spec = {"kind": "mccnn_fast", "channels": student.spec.channels, "hidden_channels": student.spec.hidden_channels}
    base = resolve_model("mccnn_wta").to_dict()
    return {**base, "name": f"mccnn_fast_h{student.spec.hidden_channels}_wta", "cost_network": spec,
            "description": f"MC-CNN fast distilled to {student.spec.hidden_channels} hidden channels + WTA, raw"}


def save_student(path: Path, student: MatchingCostNet, meta: dict) -> None:
    write_checkpoint(path, student_preset(student), student.state_dict(), None, meta)


def train_distil_tower(cfg: TrainConfig) -> Path:
    """Run (or resume) a ``distil_tower`` stage; returns the best checkpoint's path."""
    if cfg.iterations < 1 or cfg.val_every_iterations < 1:
        raise InputError("stage distil_tower needs iterations >= 1 and val_every_iterations >= 1")
    dcfg = DistilConfig.from_dict(cfg.distil)
    if cfg.threads:
        torch.set_num_threads(int(cfg.threads))
    train_pairs, val_pairs = read_pairs(cfg.data.real_pairs or {}), read_pairs(cfg.validation_pairs or {})
    out = Path(cfg.output)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2, default=str))
    seed_everything(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    crops = CropSource(train_pairs, dcfg, cfg.crop_rows, rng)
    teacher = load_pretrained_mccnn("mccnn_fast").eval().requires_grad_(False)
    student = pruned_student(teacher, dcfg.hidden_channels,
                             [torch.cat(crops.crop(), 0) for _ in range(2 * len(train_pairs))])
    opt = torch.optim.Adam(student.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    iteration, best, seconds = 0, float("inf"), 0.0
    resume = out / "resume.pt"
    if resume.is_file():
        state = torch.load(resume, map_location="cpu", weights_only=False)
        student.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
        iteration, best, seconds = int(state["iteration"]), float(state["best"]), float(state["seconds"])
        print(f"resumed at iteration {iteration} (best {best:.5f})", flush=True)
    targets = validation_targets(teacher, val_pairs, dcfg)
    log = CSVLog(out / "log.csv", LOG_COLUMNS)
    log.drop_after(iteration)
    if iteration == 0:
        mse, agree = validation(student, targets, dcfg)
        log.write({"iteration": 0, "val_similarity_mse": mse, "val_winner_agreement": agree})
        print(f"pruned start: validation similarity mse {mse:.5f}, winners agree {agree:.4f}", flush=True)
    t0, losses = time.time() - seconds, []
    while iteration < cfg.iterations:
        loss = torch.zeros(())
        for _ in range(cfg.batch_size):
            left, right = crops.crop()
            with torch.no_grad():
                taught = (normalised_features(teacher.features_net, left),
                          normalised_features(teacher.features_net, right))
            learnt = (normalised_features(student.features_net, left),
                      normalised_features(student.features_net, right))
            loss = loss + distil_loss(learnt, taught, dcfg) / cfg.batch_size
        for group in opt.param_groups:
            group["lr"] = one_cycle_lr(iteration, cfg.iterations, dcfg.max_lr)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(student.parameters(), cfg.grad_clip)
        opt.step()
        losses.append(float(loss.detach()))
        iteration += 1
        row: dict[str, Any] = {}
        if iteration % cfg.val_every_iterations == 0 or iteration == cfg.iterations:
            mse, agree = validation(student, targets, dcfg)
            row = {"val_similarity_mse": mse, "val_winner_agreement": agree}
            if mse < best:
                best = mse
                save_student(out / "best.pt", student, {"stage": "distil_tower", "iteration": iteration,
                                                        "seed": cfg.seed, **row, "train_config": cfg.to_dict()})
                (out / "best.json").write_text(json.dumps({"iteration": iteration, **row}, indent=2))
            seconds = time.time() - t0
            torch.save({"model": student.state_dict(), "optimizer": opt.state_dict(),
                        "rng": rng.bit_generator.state,
                        "torch_rng": torch.get_rng_state(), "iteration": iteration, "best": best,
                        "seconds": seconds}, resume)
            print(f"it {iteration} {seconds:.0f}s loss {np.mean(losses[-cfg.val_every_iterations:]):.4f} "
                  f"validation mse {mse:.5f} agree {agree:.4f} (best {best:.5f})", flush=True)
        if iteration % 25 == 0 or row:
            log.write({"iteration": iteration, "loss": float(np.mean(losses[-25:])),
                       "seconds": time.time() - t0, **row})
    return out / "best.pt"
