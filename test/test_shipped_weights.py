"""The weights that ship in lrcr_ros/weights: small, reproducible (config + log beside them), loadable."""
from __future__ import annotations

import json
from dataclasses import MISSING
from pathlib import Path

import numpy as np
import pytest

from lrcr_ros.checkpoint import read_checkpoint
from lrcr_ros.eval.metrics import disparity_metrics
from lrcr_ros.model.postprocess import disparity_edges
from lrcr_ros.pipeline import StereoPipeline
from lrcr_ros.presets import WEIGHTS_DIR, Preset, config_dir, preset_names, resolve_model
from lrcr_ros.train.config import DataConfig, TrainConfig, load_train_config
from lrcr_ros.train.fine_trainer import fine_training_preset
from lrcr_ros.train.lrcr_trainer import training_preset

SHIPPED = sorted(WEIGHTS_DIR.glob("*.pt"))


def test_weights_are_small():
    assert sum(p.stat().st_size for p in SHIPPED) < 20 * 1024 * 1024


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_each_checkpoint_has_its_config_and_training_log(path: Path):
    ckpt = read_checkpoint(path)
    logs = WEIGHTS_DIR / "logs" / path.stem
    cfg = json.loads((logs / "config.json").read_text())
    assert cfg["seed"] == ckpt["meta"]["seed"] and cfg["stage"] == ckpt["meta"]["stage"]
    assert (logs / "log.csv").read_text().count("\n") > 2 and (logs / "curves.png").stat().st_size > 0


def test_every_preset_with_weights_loads_and_runs():
    rng = np.random.default_rng(3)
    left = rng.integers(0, 255, (48, 192, 3), dtype=np.uint8)  # wider than every preset's range
    right = np.roll(left, -4, axis=1)
    for name in preset_names():
        preset = resolve_model(name)
        if not preset.weights:
            continue
        pipe = StereoPipeline.from_model(name)
        assert pipe.is_learned
        res = pipe(left, right)
        assert res.disparity.shape == (48, 192) and np.isfinite(res.disparity).all()
        assert 0.0 <= res.attention.min() and res.attention.max() <= 1.0


def shipped_and_committed_config(path: Path) -> tuple[dict, Path]:
    """The training config stored beside a shipped checkpoint, and the one committed config/train/*.yaml that
    writes to the same output folder."""
    shipped = json.loads((WEIGHTS_DIR / "logs" / path.stem / "config.json").read_text())
    matches = [c for c in sorted((config_dir() / "train").glob("*.yaml"))
               if load_train_config(c).output == shipped["output"]]
    assert len(matches) == 1, f"{path.name}: no single committed config writes to {shipped['output']}"
    return shipped, matches[0]


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_each_checkpoint_was_trained_by_a_committed_training_config(path: Path):
    """The config stored beside the weights is what a committed config/train/*.yaml gives today (with its
    output folder in runs/), so scripts/train_default.sh and scripts/train_coarse.sh reproduce what ships. A setting added to
    TrainConfig after the weights were trained must be at its default (the old computation)."""
    shipped, config = shipped_and_committed_config(path)
    committed = json.loads(json.dumps(load_train_config(config).to_dict(), default=str))
    def fill_defaults(stored: dict, now: dict, fields: dict) -> None:
        for key in set(now) - set(stored):
            default = fields[key].default_factory() if fields[key].default is MISSING else fields[key].default
            stored[key] = json.loads(json.dumps(default, default=str))

    fill_defaults(shipped, committed, TrainConfig.__dataclass_fields__)
    fill_defaults(shipped["data"], committed["data"], DataConfig.__dataclass_fields__)
    assert committed == shipped, config.name


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_each_checkpoint_embeds_the_preset_its_committed_config_trains(path: Path):
    """What a bare ``--model lrcr_ros/weights/X.pt`` runs is what training from the committed config writes today
    (the base preset's pipeline with the run's LRCR settings), so a change to the base preset shows up here."""
    _, config = shipped_and_committed_config(path)
    cfg = load_train_config(config)
    ckpt = read_checkpoint(path)
    if cfg.stage == "distil_tower":  # a tower: the WTA baseline on it (lrcr_ros/train/distil.py)
        from lrcr_ros.train.distil import DistilConfig, student_net, student_preset

        hidden = DistilConfig.from_dict(cfg.distil).hidden_channels
        expected = Preset.from_dict(student_preset(student_net(hidden))).to_dict()
    else:
        expected = (fine_training_preset(cfg) if cfg.stage == "fine_lrcr" else training_preset(cfg)).to_dict()
    stored = Preset.from_dict(ckpt["preset"]).to_dict()  # keys added since: their defaults
    assert stored == expected, config.name


PIPELINE_KEYS = ("cost_network", "cost_head", "max_disparity", "scale", "method", "postprocess", "aggregation",
                 "cross_aggregation", "coarse_lrcr", "fine_lrcr", "pad_borders", "small_images")
# presets that run their weights at another working resolution than they were trained at (the LRCR takes any
# range and scale): default at 3/4 (trained at 1/2), fast at 1/2 with the LRCR pooled by 4 and a distilled
# tower in place of the one the LRCR trained on; both at up to full
# resolution for images smaller than 640x480 (trained at one scale)
SMALL_IMAGES = {"max_scale": 1.0, "reference_size": [640, 480]}
# default's input-resolution weighted median at depth edges (fast inherits it)
EDGE_MEDIAN = {"weighted_median": True, "weighted_median_edge": 1.0, "weighted_median_radius": 7,
               "weighted_median_sigma_intensity": 0.05, "weighted_median_sigma_space": 7.0}
SHARED_WEIGHTS = {"default": ("default", {"scale": 0.75, "postprocess": {**resolve_model("lrcr_coarse").postprocess,
                                                                         "attention_fill": 0.5, **EDGE_MEDIAN},
                                          "fine_lrcr": resolve_model("default").fine_lrcr,
                                          "small_images": SMALL_IMAGES}),
                  "fast": ("default", {"scale": 0.5, "coarse_lrcr": {"levels": 32, "min_pool": 4},
                                       "small_images": SMALL_IMAGES,
                                       # the distilled tower (weights/mccnn_fast_h32.pt) in place of the wheel's
                                       "cost_network": {"kind": "mccnn_fast", "weights": "mccnn_fast_h32.pt",
                                                        "hidden_channels": 32},
                                       "postprocess": {**resolve_model("default").postprocess,
                                                       "full_res_step": True, "full_res_radius": 2,
                                                       "full_res_window": 3, "full_res_p1": 0.4,
                                                       "full_res_p2": 4.0}})}
# LRCR settings a preset runs differently from the weights it ships with (fast: two of the coarse LRCR's steps)
LRCR_DIFFERENCES = {"fast": {"steps": 2}}
# accurate: default's pipeline at the input resolution
SHARED_WEIGHTS["accurate"] = ("default", {**SHARED_WEIGHTS["default"][1], "scale": 1.0})
# default's ablations (the working-resolution LRCR's variants, each with its own fine_lrcr weights): default's
# differences, their own fine_lrcr block
SHARED_WEIGHTS.update({f"default_{v}": ("default", {**SHARED_WEIGHTS["default"][1],
                                                   "fine_lrcr": resolve_model(f"default_{v}").fine_lrcr})
                       for v in ("wo_atten", "wo_comp", "nonrecurrent")})


def test_a_bare_checkpoint_runs_the_pipeline_of_the_preset_that_ships_it():
    """``--model lrcr_ros/weights/X.pt`` runs the pipeline and LRCR settings its weights were trained with, and
    the preset that ships them the same but for the differences declared in :data:`SHARED_WEIGHTS` (``default``
    and ``fast`` run coarse.pt at other scales than its training's 1/2, and refill where its attention exceeds
    0.5; ``default`` and its ablations add their working-resolution LRCR) and :data:`LRCR_DIFFERENCES` (``fast``
    runs two of its LRCR's five steps)."""
    checked = 0
    for name in preset_names():
        preset = resolve_model(name)
        if not preset.weights or not (WEIGHTS_DIR / preset.weights).is_file():
            continue
        bare = resolve_model(str(WEIGHTS_DIR / preset.weights))
        expected = {k: getattr(bare, k) for k in PIPELINE_KEYS}
        if name in SHARED_WEIGHTS:  # the declared differences from the bare checkpoint's pipeline
            owner, differences = SHARED_WEIGHTS[name]
            assert resolve_model(owner).weights == preset.weights, name
            expected.update(differences)
        assert {k: getattr(preset, k) for k in PIPELINE_KEYS} == expected, name
        assert all({**bare.lrcr, **LRCR_DIFFERENCES.get(name, {})}.get(k) == v for k, v in preset.lrcr.items()), name
        checked += 1
    assert checked >= 4


# Golden figures of the shipped default on a real pair (Motorcycle at half size, range 64, all pixels with ground
# truth): measured with the committed weights by this test's own computation. A retrain, a changed preset or a
# changed pipeline moves them; then re-measure and update them with the README's figures.
# Motorcycle at half size (370x250) is smaller than 640x480, so default runs it at full resolution
# (small_images); held at its own 3/4 it runs the geometry of a 640x480 camera.
# {steps0_bad2, bad2, the same with postprocess.attention_fill 0 (the fill before the LRCR then uses the check alone),
#  the same with postprocess.weighted_median off (no weighted median at depth edges: the figure before it)}
GOLDEN_MOTORCYCLE_HALF = {
    "default": {"steps0_bad2": 6.973, "bad2": 6.863, "without_attention_fill": 6.943,
                "without_edge_median": 7.182},  # 2026-12-22 (sixth session), scale 1.0
    "held at 3/4": {"steps0_bad2": 8.282, "bad2": 8.245, "without_attention_fill": 8.281,
                    "without_edge_median": 8.665},  # 2026-12-22 (sixth session), scale 0.75
}  # weights/fine_lrcr.pt (iteration 1000) over coarse.pt's chain, attention_fill 0.5, edge weighted median r = 7


@pytest.mark.parametrize("geometry", list(GOLDEN_MOTORCYCLE_HALF))
def test_default_golden_figures_on_a_real_pair_and_the_refinement_changes_the_output(geometry: str, tmp_path):
    import cv2
    import skimage.data

    left, right, gt = skimage.data.stereo_motorcycle()
    size = (left.shape[1] // 2, left.shape[0] // 2)
    left, right = cv2.resize(left, size, interpolation=cv2.INTER_AREA), cv2.resize(right, size, interpolation=cv2.INTER_AREA)
    gt = cv2.resize(np.where(np.isfinite(gt), gt, 0).astype(np.float32), size, interpolation=cv2.INTER_NEAREST) / 2
    valid = gt > 0
    model = "default"
    if geometry != "default":
        model = str(tmp_path / "held.yaml")
        Path(model).write_text("extends: default\nsmall_images: null\n")
    golden = GOLDEN_MOTORCYCLE_HALF[geometry]
    got = {}
    disps = {}
    for key, steps in (("steps0_bad2", 0), ("bad2", None)):
        # float32: the reference on every machine (bfloat16 features, where auto picks them, move the figures by
        # about 0.1 point: test_model_precision)
        pipe = StereoPipeline.from_model(model, max_disparity=64, steps=steps, threads=2, precision="float32")
        result = pipe(left, right, right_view=False)
        assert result.working_scale == (1.0 if geometry == "default" else 0.75)
        disps[key] = result.disparity
        got[key] = disparity_metrics(disps[key], gt, valid)["bad2"]
    assert float(np.abs(disps["bad2"] - disps["steps0_bad2"]).max()) > 0.5  # the refinement does something
    # a regression guard on a pair that trained and chose nothing: the refinement is no worse than skipping it
    assert got["bad2"] <= got["steps0_bad2"], got
    for key in ("steps0_bad2", "bad2"):
        assert abs(got[key] - golden[key]) < 0.05, (key, got[key], golden[key])
    # the attention map as a second fill mask (postprocess.attention_fill): switched off, the figure before it
    pipe.set_postprocess(attention_fill=0.0)
    without = pipe(left, right, right_view=False).disparity
    assert not np.array_equal(without, disps["bad2"])
    assert abs(disparity_metrics(without, gt, valid)["bad2"] - golden["without_attention_fill"]) < 0.05
    # the weighted median at depth edges (postprocess.weighted_median): switched off, the figure before it
    pipe.set_postprocess(attention_fill=0.5, weighted_median=False)
    plain = pipe(left, right, right_view=False).disparity
    edges = disparity_edges(plain, 1.0)
    np.testing.assert_array_equal(plain[~edges], disps["bad2"][~edges])  # it changes depth edges only
    assert not np.array_equal(plain[edges], disps["bad2"][edges])
    assert abs(disparity_metrics(plain, gt, valid)["bad2"] - golden["without_edge_median"]) < 0.05
