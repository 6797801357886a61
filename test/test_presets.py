"""Preset files: ``extends`` (merge rules, null resets, cycles, unknown bases) and ranges."""
from __future__ import annotations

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
    assert fast.weights == default.weights and fast.scale == 0.375 and fast.lrcr == default.lrcr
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

    # default: the working-resolution LRCR's four steps, not its coarse chain's five; fast: the coarse LRCR's
    assert default_steps(resolve_model("default")) == 4
    assert default_steps(resolve_model("fast")) == 5
    assert default_steps(resolve_model("mccnn_wta")) == 1
