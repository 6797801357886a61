"""The seed study's grouping, spread and ordering counts (lrcr_ros/eval/seeds.py)."""
from __future__ import annotations

import json

import pytest

from lrcr_ros.checkpoint import read_checkpoint, write_checkpoint
from lrcr_ros.errors import InputError
from lrcr_ros.eval.seeds import RunInfo, group_by_seed, main, ordering_summary, report, run_info, seed_table
from lrcr_ros.presets import WEIGHTS_DIR

INFOS = {"a0": RunInfo("full", 0), "a1": RunInfo("full", 1), "c0": RunInfo("wo_comp", 0),
         "c1": RunInfo("wo_comp", 1), "n1": RunInfo("nonrecurrent", 1), "wta": None}


def _row(model, step, bad2):
    return {"model": model, "step": step, "bad2": bad2}


ROWS = [_row("wta", None, 9.0), _row("sgbm", None, 8.0),
        _row("a0", 1, 5.0), _row("a0", 2, 4.0), _row("a1", 1, 6.0), _row("a1", 2, 6.5),
        _row("c0", 1, 5.0), _row("c0", 2, 4.5), _row("c1", 1, 6.0), _row("c1", 2, 6.0),
        _row("n1", None, 7.0)]


def test_group_by_seed_keys_values_and_leaves_out_untrained_rows():
    groups = group_by_seed(ROWS, INFOS, "bad2")
    assert groups == {("full", 1): {0: 5.0, 1: 6.0}, ("full", 2): {0: 4.0, 1: 6.5},
                      ("wo_comp", 1): {0: 5.0, 1: 6.0}, ("wo_comp", 2): {0: 4.5, 1: 6.0},
                      ("nonrecurrent", 1): {1: 7.0}}


def test_group_by_seed_refuses_one_seed_twice():
    infos = {**INFOS, "a0_copy": RunInfo("full", 0)}
    with pytest.raises(InputError, match="seed 0"):
        group_by_seed(ROWS + [_row("a0_copy", 1, 5.0)], infos, "bad2")


def test_seed_table_mean_range_and_paper_order():
    table = seed_table(group_by_seed(ROWS, INFOS, "bad2"), ">2 px %").splitlines()
    assert table[0] == "| method | step | seed 0 | seed 1 | mean >2 px % | range |"
    assert [line.split(" | ")[0] for line in table[2:]] == ["| non-recurrent", "| w/o comp", "| w/o comp",
                                                           "| LRCR", "| LRCR"]
    assert table[2] == "| non-recurrent | t=1 |  | 7.000 | 7.000 | 0.000 |"
    assert table[6] == "| LRCR | t=2 | 4.000 | 6.500 | 5.250 | 2.500 |"


def test_ordering_summary_counts_seed_by_seed():
    lines = ordering_summary(group_by_seed(ROWS, INFOS, "bad2"))
    # t=2 below t=1: seed 0 yes (4 < 5), seed 1 no (6.5 > 6)
    assert lines[0] == "LRCR t=2 below its t=1: 1 of 2 seeds (mean change -0.250)"
    # only seed 1 has a non-recurrent run: 6.5 < 7
    assert lines[1] == "LRCR t=2 below non-recurrent t=1: 1 of 1 seeds (mean difference -0.500)"
    # seed 0: 4 < 4.5, seed 1: 6.5 > 6
    assert lines[2] == "LRCR t=2 below w/o comp t=2: 1 of 2 seeds (mean difference +0.000)"


def test_run_info_reads_variant_and_seed_of_presets_and_checkpoints(tmp_path):
    assert run_info("default") == RunInfo("full", 0)
    assert run_info("lrcr_wo_atten") == RunInfo("wo_atten", 0)
    assert run_info("mccnn_wta") is None
    ckpt = read_checkpoint(WEIGHTS_DIR / "lrcr_nonrecurrent.pt")
    path = tmp_path / "seed7.pt"
    write_checkpoint(path, ckpt["preset"], ckpt["cost_net"], ckpt["lrcr"], {**ckpt["meta"], "seed": 7})
    assert run_info(str(path)) == RunInfo("nonrecurrent", 7)


def test_main_writes_a_section_per_table_and_names_a_missing_one(tmp_path, capsys):
    table = tmp_path / "table1.json"
    table.write_text(json.dumps({"dataset": "motorcycle", "frames": 1, "postprocess": "preset",
                                 "rows": [_row("default", 1, 5.5), _row("default", 2, 5.4),
                                          _row("lrcr_wo_comp", 2, 5.6), _row("sgbm", None, 8.8)]}))
    assert main([str(table)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("#### motorcycle (1 frame(s)), post-processing: preset")
    assert "| LRCR | t=2 | 5.400 | 5.400 | 0.000 |" in out
    assert "- LRCR t=2 below w/o comp t=2: 1 of 1 seeds (mean difference -0.200)" in out
    assert main([str(tmp_path / "missing.json")]) == 2
    assert "no such table" in capsys.readouterr().err


def test_report_merges_tables_of_one_dataset_and_keeps_others_apart(tmp_path):
    def table(name, dataset, rows, **extra):
        path = tmp_path / f"{name}.json"
        path.write_text(json.dumps({"dataset": dataset, "frames": 1, "postprocess": "preset", "rows": rows,
                                    **extra}))
        return path

    shipped = table("shipped", "motorcycle", [_row("default", 1, 5.5)])
    other = table("other", "synthetic", [_row("default", 1, 27.5)])
    assert report([shipped, other]).count("| LRCR | t=1 |") == 2
    with pytest.raises(InputError, match="two rows"):  # the same run in two merged tables
        report([shipped, table("again", "motorcycle", [_row("default", 1, 5.5)])])
    # another generator setting of the synthetic split is a section of its own; its size alone is not
    size = {"height": 240, "width": 320, "max_disparity": 64}
    photo = table("photo", "synthetic", [_row("default", 1, 20.0)], synthetic={**size, "photo_texture_fraction": 1.0})
    plain = table("plain", "synthetic", [_row("lrcr_wo_comp", 1, 27.0)], synthetic=size)
    md = report([other, plain, photo])
    assert md.count("#### synthetic") == 2 and "generator: photo_texture_fraction=1.0" in md
    assert "generator: height" not in md and md.count("| LRCR | t=1 |") == 2
