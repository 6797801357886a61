"""Training sets for the LRCR: cost volumes of the frozen cost network (and aggregation) with ground truth.

The cost network is fixed while the LRCR trains, so each synthetic pair is turned into its two cost volumes
once (through the same preprocessing as inference) and kept in memory as float16; batches are drawn from that
cache with a left-right flip augmentation (a horizontally flipped right volume is a left volume of the mirrored
pair, so flipping swaps the views).
"""
from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import Tensor

from ..data.resize import ground_truth_at
from ..data.sample import StereoSample
from ..model.stereo_model import StereoModel
from ..pipeline import working_images


@dataclass
class VolumeBatch:
    """(B, D, h, w) volumes and (B, 1, h, w) ground truth and masks at the working resolution."""

    vol_l: Tensor
    vol_r: Tensor
    gt_l: Tensor
    gt_r: Tensor
    valid_l: Tensor
    valid_r: Tensor
    ctx_l: Tensor | None = None  # (B, C, h, w) image context of each view, for LRCRs that take one
    ctx_r: Tensor | None = None

    def to(self, device: torch.device | str) -> "VolumeBatch":
        return VolumeBatch(*(None if t is None else t.to(device) for t in (
            self.vol_l, self.vol_r, self.gt_l, self.gt_r, self.valid_l, self.valid_r, self.ctx_l, self.ctx_r)))

    @property
    def context(self) -> tuple[Tensor, Tensor] | tuple[None, None]:
        return (self.ctx_l, self.ctx_r) if self.ctx_l is not None and self.ctx_r is not None else (None, None)


def jitter_vertically(image: np.ndarray, dy: float) -> np.ndarray:
    """Shift an image by ``dy`` pixels vertically (sub-pixel, bilinear, border replicated)."""
    h, w = image.shape[:2]
    m = np.float32([[1, 0, 0], [0, 1, dy]])
    return cv2.warpAffine(image, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def lrcr_ground_truth(disp: np.ndarray, valid: np.ndarray, work_size: tuple[int, int], scale: float, factor: int
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Ground truth in the LRCR's units: at the working resolution, or pooled by ``factor`` (coarse-to-fine
    presets: size ``ceil(h / f) x ceil(w / f)``, level ``k`` centred on working disparity ``k f + (f - 1) / 2``,
    the inverse of :func:`lrcr_ros.model.coarse.upsample_coarse_disparity`)."""
    if factor == 1:
        return ground_truth_at(disp, valid, work_size, scale)
    size = (-(-work_size[0] // factor), -(-work_size[1] // factor))
    return ground_truth_at(disp, valid, size, scale / factor, (factor - 1) / 2.0 / factor)


def sample_images(model: StereoModel, sample: StereoSample, jitter: float, rng: np.random.Generator
                  ) -> tuple[np.ndarray, np.ndarray, tuple[Tensor, ...]]:
    """One sample -> standardised working-resolution images and (gt_l, gt_r, valid_l, valid_r) tensors at the
    LRCR's resolution (pooled for coarse-to-fine presets)."""
    if sample.disparity is None:
        raise ValueError(f"sample {sample.name!r} has no ground truth; LRCR training needs the left view's")
    if sample.disparity_right is None:  # real pairs: the left view's ground truth only; the right view unlabelled
        sample = replace(sample, disparity_right=np.zeros(sample.shape, np.float32),
                         valid_right=np.zeros(sample.shape, bool))
    right = sample.right
    if jitter > 0:
        right = jitter_vertically(right, float(rng.uniform(-jitter, jitter)))
    scale = float(model.preset.scale)
    gl, gr, _ = working_images(sample.left, right, scale)
    size = gl.shape
    valid_l = sample.valid if sample.valid is not None else np.ones(sample.shape, bool)
    valid_r = sample.valid_right if sample.valid_right is not None else np.ones(sample.shape, bool)
    f = model.pool_factor
    d_l, v_l = lrcr_ground_truth(sample.disparity, valid_l, size, scale, f)
    d_r, v_r = lrcr_ground_truth(sample.disparity_right, valid_r, size, scale, f)
    dmax = -(-model.num_disparities // f) - 1  # pixels outside the model's range are not labelled
    v_l &= d_l <= dmax
    v_r &= d_r <= dmax
    as_t = lambda a: torch.from_numpy(np.ascontiguousarray(a))[None]  # noqa: E731
    return gl, gr, (as_t(d_l), as_t(d_r), as_t(v_l), as_t(v_r))


@torch.no_grad()
def volumes_of(model: StereoModel, samples: list[StereoSample], jitter: float, rng: np.random.Generator
               ) -> list[tuple[Tensor, ...]]:
    """Samples of one size -> [(vol_l, vol_r, gt_l, gt_r, valid_l, valid_r[, ctx_l, ctx_r])], the volumes (as
    the LRCR sees them: pooled for coarse-to-fine presets) and the image context (LRCRs that take one) as
    float16.

    The pairs go through the cost network and the aggregation as one batch (the aggregation's scanline loop
    then runs once for all of them).
    """
    prepared = [sample_images(model, s, jitter, rng) for s in samples]
    device = next(model.cost_net.parameters()).device
    tl = torch.from_numpy(np.stack([p[0] for p in prepared]))[:, None].to(device)
    tr = torch.from_numpy(np.stack([p[1] for p in prepared]))[:, None].to(device)
    vol_l, vol_r, feats = model.volumes_and_features(tl, tr)
    vol_l, vol_r = model.lrcr_volumes(vol_l, vol_r)
    ctx_l, ctx_r = model.lrcr_context(feats)
    context = (lambda i: ()) if ctx_l is None else (lambda i: (ctx_l[i].half().cpu(), ctx_r[i].half().cpu()))
    return [(vol_l[i].half().cpu(), vol_r[i].half().cpu(), *prepared[i][2], *context(i)) for i in range(len(samples))]


class VolumeSet:
    """An in-memory set of training volumes; :meth:`batches` yields shuffled, optionally flipped batches."""

    def __init__(self, items: list[tuple[Tensor, ...]]) -> None:
        if not items:
            raise ValueError("empty training set")
        self.items = items

    def __len__(self) -> int:
        return len(self.items)

    @staticmethod
    def build(model: StereoModel, samples: Iterable[StereoSample], jitter: float, seed: int,
              progress: bool = False, chunk: int = 8) -> "VolumeSet":
        """Volumes of all samples, ``chunk`` pairs at a time (pairs of one chunk must share their size)."""
        rng = np.random.default_rng(seed)
        items: list[tuple[Tensor, ...]] = []
        pending: list[StereoSample] = []
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(desc="cost volumes", unit="pair", leave=False)
        for sample in samples:
            pending.append(sample)
            if len(pending) == chunk:
                items += volumes_of(model, pending, jitter, rng)
                pending = []
                if bar is not None:
                    bar.update(chunk)
        if pending:
            items += volumes_of(model, pending, jitter, rng)
        if bar is not None:
            bar.close()
        return VolumeSet(items)

    def save(self, path: str | Path) -> None:
        """Write the set atomically (a cache shared by runs with the same cost volumes and data)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        torch.save(self.items, tmp)
        tmp.replace(path)

    @staticmethod
    def load(path: str | Path) -> "VolumeSet":
        return VolumeSet(torch.load(path, weights_only=True))

    def extend(self, other: "VolumeSet") -> "VolumeSet":
        """Both sets' items in one set (e.g. synthetic pairs and crops of real ones)."""
        return VolumeSet(self.items + other.items)

    def crop_size(self) -> tuple[int, int]:
        """The largest (h, w) every item has: what :meth:`batches` crops items of several sizes to."""
        return (min(int(t[0].shape[-2]) for t in self.items), min(int(t[0].shape[-1]) for t in self.items))

    def batch(self, indices: list[int], flip: list[bool] | None = None,
              crop: tuple[int, int] | None = None, rng: np.random.Generator | None = None) -> VolumeBatch:
        """Items stacked; ``flip`` mirrors some (views swapped); ``crop`` cuts each to (h, w) at a random place
        (``rng``), so items of several sizes batch together."""
        n_cols = len(self.items[indices[0]])
        cols: list[list[Tensor]] = [[] for _ in range(n_cols)]
        for k, i in enumerate(indices):
            item = self.items[i]
            if crop is not None:
                h, w = item[0].shape[-2:]
                y0 = int(rng.integers(0, h - crop[0] + 1)) if rng is not None else 0
                x0 = int(rng.integers(0, w - crop[1] + 1)) if rng is not None else 0
                item = tuple(t[..., y0: y0 + crop[0], x0: x0 + crop[1]] for t in item)
            if flip is not None and flip[k]:  # mirror the pair: views swap, everything flips horizontally
                swapped = [item[j ^ 1] for j in range(n_cols)]  # (l, r) pairs sit at (2k, 2k + 1)
                item = tuple(t.flip(-1) for t in swapped)
            for c, t in zip(cols, item):
                c.append(t)
        stacked = [torch.stack(c) for c in cols]
        vl, vr, gl, gr, ml, mr = stacked[:6]
        ctx = [t.float() for t in stacked[6:8]] if n_cols >= 8 else [None, None]
        return VolumeBatch(vl.float(), vr.float(), gl, gr, ml, mr, *ctx)

    def batches(self, batch_size: int, rng: np.random.Generator, augment: bool = True) -> Iterator[VolumeBatch]:
        """Shuffled batches, half of the items mirrored when ``augment``; items of several sizes are cropped
        at random to :meth:`crop_size`."""
        order = rng.permutation(len(self.items))
        crop = self.crop_size()
        same = all(tuple(t[0].shape[-2:]) == crop for t in self.items)
        for start in range(0, len(order) - batch_size + 1, batch_size):
            idx = [int(i) for i in order[start: start + batch_size]]
            flips = [bool(f) for f in rng.random(len(idx)) < 0.5] if augment else None
            yield self.batch(idx, flips, None if same else crop, rng)
