"""StereoPipeline: input validation, equivalent inputs give the same disparity, every method and variant runs
through it, early exit, live settings, and the disparity of a known shift."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
import yaml

from lrcr_ros.errors import InputError
from lrcr_ros.pipeline import StereoPipeline, StereoResult, validate_pair
from lrcr_ros.presets import preset_names, resolve_model

torch.set_num_threads(1)


def _write_preset(tmp: Path, name: str, **overrides) -> str:
    preset = {"name": name, "cost_network": {"kind": "mccnn_fast", "weights": "pretrained"}, "cost_head": "fast",
              "max_disparity": 16, "scale": 0.5, "method": "wta",
              "postprocess": {"subpixel": True, "median": True, "bilateral": False}}
    preset.update(overrides)
    path = tmp / f"{name}.yaml"
    path.write_text(yaml.safe_dump(preset))
    return str(path)


def _lrcr_preset(tmp: Path, variant: str = "full", steps: int = 3, **lrcr) -> str:
    """An LRCR preset without weights (random ones): fine for running and timing, not for accuracy."""
    return _write_preset(tmp, f"lrcr_{variant}", method="lrcr", scale=0.25, weights=None,
                         lrcr={"steps": steps, "variant": variant, "hidden": [6, 6, 6, 6], "head_channels": 6,
                               **lrcr},
                         postprocess={"subpixel": False, "median": False, "bilateral": False})


@pytest.fixture(scope="module")
def wta_pipe(tmp_path_factory) -> StereoPipeline:
    # float32: the equivalence tests compare to 1e-3, below bfloat16's rounding of the features (test_model_precision)
    return StereoPipeline.from_model(_write_preset(tmp_path_factory.mktemp("presets"), "tiny"), precision="float32")


@pytest.fixture(scope="module")
def motorcycle_small() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Motorcycle pair at a quarter of its size (185x125, disparities up to 15) and its ground truth."""
    from skimage.data import stereo_motorcycle

    left, right, gt = stereo_motorcycle()
    size = (185, 125)
    gt_small = cv2.resize(np.where(np.isfinite(gt), gt, 0).astype(np.float32), size,
                          interpolation=cv2.INTER_NEAREST) / 4.0
    valid = cv2.resize(np.isfinite(gt).astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
    return (cv2.resize(left, size, interpolation=cv2.INTER_AREA), cv2.resize(right, size, interpolation=cv2.INTER_AREA),
            np.where(valid, gt_small, np.nan))


def _shifted_pair(shift: int, h: int = 64, w: int = 96) -> tuple[np.ndarray, np.ndarray]:
    """Smooth random texture, uint8; L(x) = R(x - shift) (a fronto-parallel plane at disparity ``shift``)."""
    rng = np.random.default_rng(5)
    big = cv2.GaussianBlur(rng.uniform(0, 255, (h, w + shift)).astype(np.float32), (0, 0), 1.2)
    big = np.clip((big - big.mean()) * 3 + 128, 0, 255).astype(np.uint8)
    return big[:, :w].copy(), big[:, shift: shift + w].copy()


# -- validation -----------------------------------------------------------------------------------------------
GOOD = np.zeros((20, 30), np.uint8)


@pytest.mark.parametrize("left,right,message", [
    (np.zeros((20, 30), np.uint8), np.zeros((20, 31), np.uint8), "differ in size"),
    (np.zeros((0, 30), np.uint8), GOOD, "empty"),
    (GOOD, np.zeros((20, 30, 3), np.uint8)[:, :0], "empty"),
    (np.zeros((20, 30), np.int32), GOOD, "dtype int32"),
    (GOOD, np.zeros((20, 30), bool), "dtype bool"),
    (np.full((20, 30), np.nan, np.float32), np.zeros((20, 30), np.float32), "non-finite"),
    (np.zeros((20, 30), np.float64), np.full((20, 30), np.inf), "non-finite"),
    (np.zeros((8, 30), np.uint8), np.zeros((8, 30), np.uint8), "at least 12x12"),
    (np.zeros((20, 30, 2), np.uint8), np.zeros((20, 30, 2), np.uint8), "2 channels"),
    (np.zeros((20, 30, 3, 1), np.uint8), GOOD, "not an image"),
    ([[0] * 30] * 20, GOOD, "numpy array"),
])
def test_invalid_pairs_raise_input_error_naming_the_problem(left, right, message: str, wta_pipe) -> None:
    with pytest.raises(InputError, match=message):
        validate_pair(left, right)
    with pytest.raises(InputError, match=message):  # the pipeline checks before any tensor work
        wta_pipe(left, right)


def test_which_image_is_wrong_is_named() -> None:
    with pytest.raises(InputError, match="^right image"):
        validate_pair(GOOD, np.zeros((20, 30), np.int8))
    with pytest.raises(InputError, match="^left image"):
        validate_pair(np.full((20, 30), np.nan), GOOD.astype(np.float64))


# -- equivalent inputs ------------------------------------------------------------------------------------------
def test_equivalent_inputs_give_the_same_disparity(wta_pipe, motorcycle_small) -> None:
    """gray uint8 == the same image as uint16 * 257 == float in [0, 1] == 3 equal channels == a 1-channel stack."""
    left, right, _ = motorcycle_small
    gl, gr = cv2.cvtColor(left, cv2.COLOR_RGB2GRAY), cv2.cvtColor(right, cv2.COLOR_RGB2GRAY)
    ref = wta_pipe(gl, gr).disparity
    variants = {
        "uint16": (gl.astype(np.uint16) * 257, gr.astype(np.uint16) * 257),
        "float32": (gl.astype(np.float32) / 255, gr.astype(np.float32) / 255),
        "float64": (gl / 255.0, gr / 255.0),
        "rgb": (np.dstack([gl] * 3), np.dstack([gr] * 3)),
        "gray_hw1": (gl[:, :, None], gr[:, :, None]),
    }
    for name, (a, b) in variants.items():
        out = wta_pipe(a, b).disparity
        assert float(np.abs(out - ref).max()) < 1e-3, name


def test_bgr_and_rgba_inputs_match_rgb(wta_pipe, motorcycle_small) -> None:
    left, right, _ = motorcycle_small
    ref = wta_pipe(left, right, channel_order="rgb").disparity
    bgr = wta_pipe(left[:, :, ::-1].copy(), right[:, :, ::-1].copy(), channel_order="bgr").disparity
    np.testing.assert_allclose(bgr, ref, atol=1e-3)
    alpha = np.full(left.shape[:2] + (1,), 255, np.uint8)
    rgba = wta_pipe(np.dstack([left, alpha]), np.dstack([right, alpha])).disparity
    np.testing.assert_allclose(rgba, ref, atol=1e-3)
    # and the channel order matters for a colour image: BGR read as RGB is a different gray image
    assert float(np.abs(wta_pipe(left[:, :, ::-1].copy(), right[:, :, ::-1].copy()).disparity - ref).max()) > 0


# -- results ----------------------------------------------------------------------------------------------------
def test_wta_result_structure_and_accuracy_on_motorcycle(wta_pipe, motorcycle_small) -> None:
    left, right, gt = motorcycle_small
    res = wta_pipe(left, right)
    assert isinstance(res, StereoResult) and res.model == "tiny" and res.steps_run == 1
    for m in (res.disparity, res.disparity_right, res.attention, res.attention_right):
        assert m.shape == left.shape[:2] and m.dtype == np.float32
    assert {"preprocess", "features", "cost_volume", "wta", "postprocess", "total"} <= set(res.timings)
    assert res.timings["total"] >= res.timings["features"] > 0
    assert 0 <= float(res.disparity.min()) and float(res.disparity.max()) <= 16
    assert 0 <= float(res.attention.min()) and float(res.attention.max()) <= 1
    valid = np.isfinite(gt)
    bad2 = float((np.abs(res.disparity - gt)[valid] > 2).mean())
    assert bad2 < 0.2, bad2  # measured 0.147 here (quarter size, 8 working levels); swapped views give 0.78
    no_right = wta_pipe(left, right, right_view=False)
    assert no_right.disparity_right is None and no_right.attention_right is None
    np.testing.assert_array_equal(no_right.disparity, res.disparity)


@pytest.mark.parametrize("shift", [6, 10])
def test_known_shift_is_recovered_through_scale_and_upsampling(wta_pipe, shift: int) -> None:
    """Working at half resolution, the full-resolution output is the true shift in the interior."""
    left, right = _shifted_pair(shift)
    res = wta_pipe(left, right)
    interior = res.disparity[12:-12, shift + 12: -12]
    assert float(np.median(np.abs(interior - shift))) < 0.3
    assert float((np.abs(interior - shift) < 1).mean()) > 0.95
    interior_r = res.disparity_right[12:-12, 12: -shift - 12]
    assert float((np.abs(interior_r - shift) < 1).mean()) > 0.95


def test_input_scale_searches_a_wider_range_coarser_at_the_input_size(tmp_path: Path) -> None:
    """input_scale 0.5 on the 16 px tiny preset: a quarter of the input resolution, 32 input px of range."""
    pipe = StereoPipeline.from_model(_write_preset(tmp_path, "tiny"), input_scale=0.5)
    assert (pipe.working_scale, pipe.delta_d) == (0.25, 0.125)
    left, right = _shifted_pair(22, h=96, w=160)  # beyond the preset's 16 px, inside 32
    res = pipe(left, right)
    assert res.disparity.shape == (96, 160) and res.attention.shape == (96, 160)
    interior = res.disparity[16:-16, 40:-16]
    assert float((np.abs(interior - 22) < 2).mean()) > 0.9
    with pytest.raises(InputError, match="max_disparity 32 at input_scale 0.5 is not smaller than the image "
                                         "width 32"):
        pipe(left[:, :32], right[:, :32])
    with pytest.raises(InputError, match="input_scale must be in"):
        pipe.set_input_scale(0.05)


def test_a_small_image_runs_at_the_scale_its_preset_gives_it_and_its_facts_follow(tmp_path: Path) -> None:
    """``small_images``: a pair with a quarter of the reference's pixels runs at twice the scale, exactly as
    the same preset fixed at that scale; the reference size runs the preset itself; ``input_scale`` applies on
    top; the node's DisparityImage numbers are those of the scale the size ran at."""
    from lrcr_ros.ros.outputs import PipelineFacts

    rule = {"max_scale": 1.0, "reference_size": [160, 96]}
    pipe = StereoPipeline.from_model(_write_preset(tmp_path, "sized", small_images=rule), precision="float32")
    fixed = StereoPipeline.from_model(_write_preset(tmp_path, "fixed", scale=1.0), precision="float32")
    assert pipe.at_size(96, 160) is pipe and pipe.at_size(200, 300) is pipe
    small = pipe.at_size(48, 80)
    assert small.working_scale == 1.0 and small.model.cost_net is pipe.model.cost_net
    assert pipe.working_scale == 0.5 and pipe.preset.scale == 0.5  # the pipeline itself is unchanged

    left, right = _shifted_pair(6, h=48, w=80)
    got, want = pipe(left, right), fixed(left, right)
    assert got.working_scale == 1.0 and want.working_scale == 1.0
    np.testing.assert_array_equal(got.disparity, want.disparity)
    np.testing.assert_array_equal(got.disparity_right, want.disparity_right)
    big_left, big_right = _shifted_pair(6, h=96, w=160)
    assert pipe(big_left, big_right).working_scale == 0.5

    assert PipelineFacts.of(pipe, 48, 80) == PipelineFacts(16, 1.0, 1.0 / 16.0)
    assert PipelineFacts.of(pipe, 96, 160) == PipelineFacts(8, 0.5, 1.0 / 16.0)
    pipe.set_input_scale(0.5)
    assert pipe(left, right).working_scale == 0.5 and PipelineFacts.of(pipe, 48, 80).scale == 0.5


@pytest.mark.parametrize("variant", ["full", "wo_comp", "wo_atten", "nonrecurrent"])
def test_every_lrcr_variant_runs_through_the_pipeline(tmp_path: Path, variant: str) -> None:
    pipe = StereoPipeline.from_model(_lrcr_preset(tmp_path, variant, steps=3))
    assert pipe.is_learned
    left, right = _shifted_pair(8)
    res = pipe(left, right, keep_steps=True)
    expected = 1 if variant == "nonrecurrent" else 3
    assert res.steps_run == expected and len(res.steps) == expected
    assert "lrcr" in res.timings
    for step in res.steps:
        for m in (step.disparity, step.disparity_right, step.attention, step.attention_right):
            assert m.shape == left.shape and m.dtype == np.float32
        assert 0 <= float(step.attention.min()) and float(step.attention.max()) <= 1
        assert 0 <= float(step.attention_right.min()) and float(step.attention_right.max()) <= 1
    np.testing.assert_array_equal(res.steps[-1].disparity, res.disparity)
    np.testing.assert_array_equal(res.steps[-1].attention, res.attention)


def test_steps_and_early_exit_through_the_pipeline(tmp_path: Path) -> None:
    pipe = StereoPipeline.from_model(_lrcr_preset(tmp_path, "full", steps=4))
    left, right = _shifted_pair(8)
    assert pipe.steps == 4 and pipe(left, right).steps_run == 4
    assert pipe(left, right, steps=2).steps_run == 2
    pipe.set_steps(3)
    assert pipe(left, right).steps_run == 3
    pipe.early_exit = 1.01  # attention < 1 everywhere: quiet after the first step
    assert pipe(left, right).steps_run == 1
    with pytest.raises(InputError, match="steps"):
        pipe.set_steps(-1)
    with pytest.raises(InputError, match="steps"):
        pipe.set_steps(33)
    assert StereoPipeline.from_model(_lrcr_preset(tmp_path, "full", steps=4), steps=2).steps == 2


def test_preset_early_exit_setting_is_honoured(tmp_path: Path) -> None:
    pipe = StereoPipeline.from_model(_lrcr_preset(tmp_path, "full", steps=5, early_exit=1.01))
    assert pipe(*_shifted_pair(8)).steps_run == 1


def test_max_disparity_override(tmp_path: Path, wta_pipe) -> None:
    wide = StereoPipeline.from_model(_write_preset(tmp_path, "tiny"), max_disparity=32)
    assert wide.max_disparity == 32 and wta_pipe.max_disparity == 16
    left, right = _shifted_pair(22)  # beyond the 16 px range, inside 32
    interior = wide(left, right).disparity[12:-12, 34:-12]
    assert float((np.abs(interior - 22) < 1).mean()) > 0.95
    with pytest.raises(InputError, match="cannot change range"):
        StereoPipeline.from_model(_lrcr_preset(tmp_path), max_disparity=32)
    with pytest.raises(InputError, match="16..512"):
        StereoPipeline.from_model(_write_preset(tmp_path, "tiny"), max_disparity=600)


def test_a_range_wider_than_256_reaches_its_far_disparities(tmp_path: Path) -> None:
    """Range 300 at the preset's scale 0.5 (150 working levels) finds a plane at 280 px that range 256 cannot
    reach; the node's numbers follow the range."""
    from lrcr_ros.ros.outputs import PipelineFacts

    wide = StereoPipeline.from_model(_write_preset(tmp_path, "tiny"), max_disparity=300, precision="float32")
    capped = StereoPipeline.from_model(_write_preset(tmp_path, "tiny"), max_disparity=256, precision="float32")
    left, right = _shifted_pair(280, h=48, w=480)
    got = wide(left, right)
    assert got.working_scale == 0.5 and got.disparity.shape == (48, 480) and wide.preset.num_disparities == 150
    interior = got.disparity[12:-12, 292:-12]
    assert float((np.abs(interior - 280) < 1).mean()) > 0.95
    assert float((np.abs(capped(left, right).disparity[12:-12, 292:-12] - 280) < 1).mean()) < 0.05
    assert PipelineFacts.of(wide, 48, 480) == PipelineFacts(150, 0.5, 1.0 / 16.0)


def test_postprocess_switches_change_the_output(tmp_path: Path, motorcycle_small) -> None:
    pipe = StereoPipeline.from_model(_write_preset(tmp_path, "pp"))
    left, right, _ = motorcycle_small
    with_all = pipe(left, right).disparity
    pipe.set_postprocess(subpixel=False, median=False)
    raw = pipe(left, right).disparity
    # without sub-pixel and filtering the output is the WTA level times the 2x upsampling, bilinear in between
    assert float(np.abs(raw - with_all).max()) > 0.1
    assert pipe.delta_d == 2.0  # integer levels at half resolution
    with pytest.raises(ValueError, match="unknown post-processing"):
        pipe.set_postprocess(sharpen=True)


def test_bad_model_and_device_are_input_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="unknown model"):
        StereoPipeline.from_model("no_such_preset")
    with pytest.raises(InputError, match="no such preset file"):
        StereoPipeline.from_model(str(tmp_path / "missing.yaml"))
    with pytest.raises(InputError, match="device"):
        StereoPipeline.from_model(_write_preset(tmp_path, "tiny"), device="tpu")


@pytest.mark.parametrize("section, settings, message", [
    ("aggregation", {"enabled": True, "p9": 1.0}, "unknown aggregation settings: p9"),
    ("cross_aggregation", {"enabled": True, "arms": 3}, "unknown cross aggregation settings: arms"),
    ("postprocess", {"subpixel": True, "sharpen": True}, "unknown post-processing settings: sharpen"),
    ("lrcr", {"variant": "bogus"}, "LRCR settings: unknown LRCR variant 'bogus'"),
])
def test_a_bad_key_or_value_in_any_preset_section_is_an_input_error(tmp_path: Path, section, settings,
                                                                    message) -> None:
    path = (_lrcr_preset(tmp_path) if section == "lrcr" else _write_preset(tmp_path, "bad"))
    preset = yaml.safe_load(Path(path).read_text())
    preset[section] = {**preset.get(section, {}), **settings}
    Path(path).write_text(yaml.safe_dump(preset))
    with pytest.raises(InputError, match=message):
        StereoPipeline.from_model(path)


def test_every_shipped_preset_parses() -> None:
    names = preset_names()
    assert "default" in names
    for name in names:
        preset = resolve_model(name)
        assert preset.method in ("wta", "lrcr") and preset.num_disparities >= 2


def test_final_output_is_the_same_with_and_without_the_kept_steps(tmp_path):
    import yaml

    preset = {"name": "steps", "cost_network": {"kind": "mccnn_fast", "weights": "pretrained"}, "cost_head": "fast",
              "max_disparity": 16, "scale": 0.5, "method": "lrcr", "pad_borders": True,
              "aggregation": {"enabled": True, "p1": 0.4, "p2": 4.0, "gradient_scale": 0.5},
              "lrcr": {"hidden": [4, 4], "head_channels": 8, "steps": 3, "residual": True, "share_views": True},
              "postprocess": {"subpixel": True, "lr_check": True, "median": True, "bilateral": True}}
    path = tmp_path / "steps.yaml"
    path.write_text(yaml.safe_dump(preset))
    pipe = StereoPipeline.from_model(str(path))
    rng = np.random.default_rng(5)
    left = rng.integers(0, 255, (40, 72, 3), dtype=np.uint8)
    right = np.roll(left, -3, axis=1)
    plain = pipe(left, right)
    kept = pipe(left, right, keep_steps=True)
    assert plain.steps_run == kept.steps_run == 3 and len(kept.steps) == 3 and not plain.steps
    np.testing.assert_array_equal(plain.disparity, kept.disparity)
    np.testing.assert_array_equal(plain.disparity_right, kept.disparity_right)
    np.testing.assert_array_equal(kept.steps[-1].disparity, kept.disparity)


@pytest.mark.parametrize("steps, takes_context", [(5, True), (0, False)])
def test_the_features_are_dropped_before_aggregation_and_the_context_is_pooled_only_when_used(
        monkeypatch, steps: int, takes_context: bool) -> None:
    """The features (as wide as the image plus the range) do not live through the aggregation: only the LRCR's
    pooled context is kept, and only when the volume's LRCR runs with one (``fast`` at steps > 0)."""
    import weakref

    from lrcr_ros.model.stereo_model import StereoModel

    made, alive_at_aggregation, contexts = [], [], []
    features, aggregate_in_place, refine = StereoModel.features, StereoModel.aggregate_in_place, StereoModel.refine

    def spy_features(self, left, right):
        out = features(self, left, right)
        made.append(weakref.ref(out))
        return out

    def spy_aggregate(self, volumes, left, right):
        alive_at_aggregation.append(made[-1]() is not None)
        return aggregate_in_place(self, volumes, left, right)

    def spy_refine(self, vol_l, vol_r, *args, context=(None, None), **kwargs):
        contexts.append(context)
        return refine(self, vol_l, vol_r, *args, context=context, **kwargs)

    monkeypatch.setattr(StereoModel, "features", spy_features)
    monkeypatch.setattr(StereoModel, "aggregate_in_place", spy_aggregate)
    monkeypatch.setattr(StereoModel, "refine", spy_refine)
    pipe = StereoPipeline.from_model("fast", max_disparity=32)
    left, right = _shifted_pair(8, h=96, w=160)
    res = pipe(left, right, steps=steps)
    assert alive_at_aggregation == [False]
    assert ("context" in res.timings) is takes_context
    if takes_context:
        c = pipe.model.lrcr.cfg.context_channels
        assert len(contexts) == 1 and all(t is not None and t.shape[1] == c for t in contexts[0])
    else:
        assert contexts == []
