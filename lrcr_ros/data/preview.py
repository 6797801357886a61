"""Preview montages of stereo samples (left | right | left disparity [| right disparity | NOC mask]).

``python -m lrcr_ros.data.preview [out.png] [--seeds 0 1 2]`` writes the synthetic example figure of docs/data.md.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from .formats import colorize_disparity, write_rgb_png
from .sample import StereoSample


def _label(image: np.ndarray, text: str) -> np.ndarray:
    out = np.ascontiguousarray(image)
    out = out.copy()
    (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)
    out[:th + 10, :tw + 10] = 0
    cv2.putText(out, text, (5, th + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def sample_row(sample: StereoSample, max_disparity: float | None = None, full: bool = False) -> np.ndarray:
    """One montage row for a sample: RGB uint8 (H, k * W, 3); unknown disparity is black."""
    top = max_disparity or sample.max_disparity
    def disp(d, valid):
        return colorize_disparity(np.where(valid, d, np.nan), top)
    tiles = [_label(sample.left[..., :3].astype(np.uint8), "left"), _label(sample.right[..., :3].astype(np.uint8), "right")]
    if sample.disparity is not None:
        tiles.append(_label(disp(sample.disparity, sample.valid), "left disparity"))
    if full and sample.disparity_right is not None:
        tiles.append(_label(disp(sample.disparity_right, sample.valid_right), "right disparity"))
    if full and sample.valid_noc is not None:
        tiles.append(_label(np.repeat(sample.valid_noc[..., None].astype(np.uint8) * 255, 3, axis=2), "NOC"))
    return np.concatenate(tiles, axis=1)


def montage(samples: list[StereoSample], max_disparity: float | None = None, full: bool = False,
            gap: int = 4) -> np.ndarray:
    """Rows of :func:`sample_row` separated by white gaps."""
    rows = [sample_row(s, max_disparity, full) for s in samples]
    width = max(r.shape[1] for r in rows)
    out = []
    for r in rows:
        out.append(np.pad(r, ((0, gap), (0, width - r.shape[1]), (0, 0)), constant_values=255))
    return np.concatenate(out, axis=0)[:-gap]


def main(argv: list[str] | None = None) -> int:
    from .synthetic import SyntheticConfig, generate_pair

    parser = argparse.ArgumentParser(description="write a montage of synthetic stereo samples")
    parser.add_argument("out", nargs="?", default="docs/figures/synthetic_example.png")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--mode", default=None, help="shapes | photo_regions | mixed (default: alternate)")
    parser.add_argument("--full", action="store_true", help="also show the right disparity and the NOC mask")
    args = parser.parse_args(argv)
    samples = []
    for i, seed in enumerate(args.seeds):
        mode = args.mode or ("shapes", "photo_regions")[i % 2]
        samples.append(generate_pair(seed, SyntheticConfig(mode=mode)))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    write_rgb_png(args.out, montage(samples, full=args.full))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
