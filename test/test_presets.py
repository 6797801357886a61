"""Preset files: ``extends`` (merge rules, null resets, cycles, unknown bases) and ranges."""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from lrcr_ros.errors import InputError
from lrcr_ros.presets import RANGE_LIMITS, resolve_model


def test_extends_merges_mappings_key_by_key_and_replaces_the_rest(tmp_path: Path) -> None:
    child = tmp_path / "child.yaml"
    child.write_text("extends: lrcr_coarse\nname: child\nscale: 0.25\nlrcr: {steps: 3}\n"
                     "postprocess: {median: false}\ncoarse_lrcr: null\n")
    base, p = resolve_model("lrcr_coarse"), resolve_model(str(child))
    assert p.name == "child" and p.scale == 0.25
    assert p.lrcr == {**base.lrcr, "steps": 3}
    assert p.postprocess == {**base.postprocess, "median": False}
    assert p.coarse_lrcr == {} and p.aggregation == base.aggregation  # null: back to the default
    # the shipped presets that extend others resolve to complete presets
    fast, default = resolve_model("fast"), resolve_model("default")
    assert fast.weights == default.weights and fast.scale == 0.5 and fast.lrcr == {**default.lrcr, "steps": 2}
    assert default.scale == 0.75 and fast.coarse_lrcr == {"levels": 32, "min_pool": 4}


def test_extends_errors_name_the_file(tmp_path: Path) -> None:
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text("extends: b.yaml\n")
    b.write_text("extends: a.yaml\n")
    with pytest.raises(InputError, match="extends itself"):
        resolve_model(str(a))
    c = tmp_path / "c.yaml"
    c.write_text("extends: nosuch\n")
    with pytest.raises(InputError, match="extends 'nosuch', which is not a preset"):
        resolve_model(str(c))


def test_range_changes_only_where_a_preset_takes_any_range() -> None:
    assert resolve_model("default").with_max_disparity(256).max_disparity == 256
    assert resolve_model("mccnn_wta").with_max_disparity(200).max_disparity == 200
    with pytest.raises(InputError, match="cannot change range"):
        resolve_model("lrcr_full").with_max_disparity(128)
    assert resolve_model("paper_kitti").with_max_disparity(228).max_disparity == 228  # its own range: unchanged
    assert resolve_model("fast").for_range(200).max_disparity == 200
    assert resolve_model("lrcr_full").for_range(200).max_disparity == 64  # a fixed range stays its own
    lo, hi = RANGE_LIMITS
    for bad in (lo - 1, hi + 1):
        with pytest.raises(InputError, match=f"{lo}..{hi}"):
            resolve_model("fast").with_max_disparity(bad)


def test_example_presets_run_the_shipped_weights_at_other_scales() -> None:
    """config/examples/*.yaml (the README's scale trade, the previous default) resolve, each named as its file,
    with default's weights."""
    from lrcr_ros.presets import config_dir

    examples = sorted((config_dir() / "examples").glob("*.yaml"))
    assert len(examples) >= 4
    for path in examples:
        preset = resolve_model(str(path))
        assert preset.name == path.stem and preset.weights == resolve_model("default").weights, path.name
        default = resolve_model("default")
        assert (preset.scale != default.scale or preset.coarse_lrcr != default.coarse_lrcr
                or preset.fine_lrcr != default.fine_lrcr), path.name


def test_default_steps_are_those_of_the_recurrent_module_that_runs() -> None:
    from lrcr_ros.model.stereo_model import default_steps

    # default: the working-resolution LRCR's four steps, not its coarse chain's five; fast: the coarse LRCR's two
    assert default_steps(resolve_model("default")) == 4
    assert default_steps(resolve_model("fast")) == 2
    assert default_steps(resolve_model("mccnn_wta")) == 1


def test_small_images_run_at_the_scale_that_gives_them_the_reference_working_pixels(tmp_path: Path) -> None:
    """``small_images``: an image with fewer pixels than the reference gets the reference's working pixels, in
    1/16 steps rounded down, between ``scale`` and ``max_scale``; the reference size and larger images keep
    ``scale``."""
    default, fast = resolve_model("default"), resolve_model("fast")
    assert default.small_images == {"max_scale": 1.0, "reference_size": [640, 480]}
    assert fast.small_images == default.small_images  # inherited
    assert default.scale_for(480, 640) == 0.75 and default.at_size(480, 640) is default
    for h, w in ((500, 741), (375, 1242), (450, 600), (2000, 2000)):
        assert default.scale_for(h, w) == 0.75 and fast.scale_for(h, w) == 0.5
    # 384x512 has 0.64 of VGA's pixels: 0.75 / 0.8 = 0.9375 exactly; 240x320 would want 1.5, capped at 1
    assert default.scale_for(384, 512) == 0.9375 and default.scale_for(240, 320) == 1.0
    assert fast.scale_for(240, 320) == 1.0 and fast.scale_for(288, 384) == 0.8125
    # never more working pixels than the reference's: a size just under VGA rounds down to scale
    for h, w in ((384, 512), (288, 384), (470, 630), (375, 450)):
        s = fast.scale_for(h, w)
        assert (h * s) * (w * s) <= 480 * 0.5 * 640 * 0.5 + 1e-6 and (s == 0.5 or s in {k / 16 for k in range(8, 17)})
    sized = default.at_size(240, 320)
    assert sized.scale == 1.0 and sized.num_disparities == 128 and default.num_disparities == 96
    assert sized.to_dict() | {"scale": 0} == default.to_dict() | {"scale": 0}

    capped = tmp_path / "capped.yaml"
    capped.write_text("extends: default\nsmall_images: {max_scale: 0.875, reference_size: [1280, 720]}\n")
    p = resolve_model(str(capped))
    assert p.scale_for(480, 640) == 0.875 and p.scale_for(720, 1280) == 0.75
    off = tmp_path / "off.yaml"
    off.write_text("extends: default\nsmall_images: null\n")
    assert resolve_model(str(off)).scale_for(24, 32) == 0.75


def test_any_range_presets_take_16_to_512_at_their_own_scale() -> None:
    """Ranges up to 512 run at the preset's scale (a coarser one loses more on images whose disparities stay
    far below the range than it gains: docs/research.md), with ``ceil(range * scale)`` working levels, pooled
    for the coarse LRCR to at most its 32 levels."""
    from lrcr_ros.model.coarse import CoarseConfig

    default, fast = resolve_model("default"), resolve_model("fast")
    assert RANGE_LIMITS == (16, 512)
    for preset in (default, fast, resolve_model("mccnn_wta")):
        wide = preset.with_max_disparity(512)
        assert wide.scale_for(1080, 1920) == preset.scale
        assert wide.num_disparities == math.ceil(512 * preset.scale)
    coarse = CoarseConfig.from_dict(default.coarse_lrcr)
    assert coarse.pool_factor(default.with_max_disparity(512).num_disparities) == 16  # 384 levels -> 24
    assert coarse.pool_factor(default.with_max_disparity(256).num_disparities) == 8
    with pytest.raises(InputError, match="16..512"):
        default.with_max_disparity(513)


@pytest.mark.parametrize("rule, message", [
    ("{max_scale: 0.5}", r"max_scale must be in \[scale = 0.75, 1\]"),
    ("{max_scale: 1.5}", r"max_scale must be in \[scale = 0.75, 1\]"),
    ("{reference_size: 640x480}", r"reference_size must be \[width, height\]"),
    ("{reference_size: [640, 0]}", r"reference_size must be \[width, height\]"),
    ("{up_to: 1.0}", "unknown keys up_to"),
])
def test_a_bad_small_images_rule_is_one_error_naming_it(tmp_path: Path, rule: str, message: str) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"extends: default\nsmall_images: {rule}\n")
    with pytest.raises(InputError, match=message):
        resolve_model(str(bad))
