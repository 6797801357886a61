"""``benchmark``: a tiny smoke run (JSON and Markdown structure, SGBM ratio from the measured numbers), the
per-process worker, and the planning / skipping / fitting helpers."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from lrcr_ros.bench import benchmark as bench
from lrcr_ros.bench.worker import MemoryProbe, time_runs
from lrcr_ros.cli import main
from lrcr_ros.errors import InputError

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def presets(tmp_path_factory) -> dict[str, str]:
    d = tmp_path_factory.mktemp("bench_presets")
    wta = {"name": "tiny_wta", "cost_network": {"kind": "mccnn_fast", "weights": "pretrained"}, "cost_head": "fast",
           "max_disparity": 16, "scale": 0.5, "method": "wta",
           "postprocess": {"subpixel": True, "median": True, "bilateral": False}}
    lrcr = {**wta, "name": "tiny_lrcr", "method": "lrcr", "weights": None,
            "lrcr": {"hidden": [4, 4, 4, 4], "head_channels": 4, "steps": 2}}
    out = {}
    for p in (wta, lrcr):
        path = d / f"{p['name']}.yaml"
        path.write_text(yaml.safe_dump(p))
        out[p["name"]] = str(path)
    return out


def _tiny_args(presets: dict[str, str], out: Path, *extra: str) -> list[str]:
    return ["benchmark", "--output", str(out), "--presets", f"{presets['tiny_wta']},{presets['tiny_lrcr']}",
            "--sizes", "96x64,64x48", "--runs", "2", "--warmup", "0", "--threads", "1",
            "--scaling-preset", presets["tiny_wta"], "--disparity-preset", presets["tiny_wta"],
            "--disparities", "16,32", "--steps-preset", presets["tiny_lrcr"], "--max-steps", "2",
            "--cold-start", "none", *extra]


def test_smoke_run_writes_json_and_markdown(presets, tmp_path: Path, capsys) -> None:
    assert main(_tiny_args(presets, tmp_path, "--in-process")) == 0
    report = json.loads((tmp_path / "benchmark.json").read_text())
    md = (tmp_path / "benchmark.md").read_text()
    assert capsys.readouterr().out.strip() == md.strip()  # the table is also printed
    m = report["machine"]
    assert {"cpu", "cores", "threads", "torch", "opencv", "load_average_start", "load_average_end"} <= set(m)
    assert m["threads"] == 1 and m["torch"] == torch.__version__ and m["cores"] >= 1
    assert report["settings"]["sizes"] == ["64x48", "96x64"]  # sorted by pixels
    rows = report["results"]
    assert [(r["preset"], r["size"]) for r in rows] == [
        ("tiny_wta", "64x48"), ("tiny_wta", "96x64"), ("tiny_lrcr", "64x48"), ("tiny_lrcr", "96x64")]
    sgbm = {(s["size"], s["max_disparity"]): s for s in report["sgbm"]}
    assert {("64x48", 16), ("96x64", 16), ("64x48", 32)} <= set(sgbm)
    for r in rows:
        assert r["runs"] == 2 and len(r["times_ms"]) == 2
        assert r["median_ms"] == pytest.approx(float(np.median(r["times_ms"])), abs=0.01)
        assert r["min_ms"] == min(r["times_ms"]) and r["stage_ms"]["features"] > 0
        ref = sgbm[(r["size"], r["max_disparity"])]
        assert r["sgbm_ms"] == ref["median_ms"] > 0  # the reference measured in this run
        assert r["ratio_vs_sgbm"] == pytest.approx(round(r["median_ms"] / ref["median_ms"], 2))
    assert rows[2]["learned"] and rows[2]["steps_run"] == 2 and not rows[2]["trained"]
    assert rows[0]["trained"] and not rows[0]["learned"]
    sc = report["scaling"]
    assert [p["size"] for p in sc["resolution"]["points"]] == ["64x48", "96x64"]
    assert sc["resolution"]["points"][0]["median_ms"] == rows[0]["median_ms"]  # reused, not re-measured
    assert [p["max_disparity"] for p in sc["max_disparity"]["points"]] == [16, 32]
    assert sc["max_disparity"]["points"][1]["sgbm_ms"] == sgbm[("64x48", 32)]["median_ms"]
    steps = sc["steps"]
    assert [p["steps"] for p in steps["points"]] == [1, 2] and [p["steps_run"] for p in steps["points"]] == [1, 2]
    pts = steps["points"]
    assert steps["lrcr_ms_per_step"] == pytest.approx(pts[1]["lrcr_min_ms"] - pts[0]["lrcr_min_ms"], abs=0.02)
    # Markdown: one table row per result with its measured median and ratio, and the scaling tables
    assert "| preset | size | max disp. |" in md and "## How the cost grows" in md
    for r in rows:
        name = r["preset"] + ("" if r["trained"] else " (untrained)")
        assert f"| {name} | {r['size']} | {r['max_disparity']} | 2 |" in md
        assert f"{r['ratio_vs_sgbm']:.1f}x" in md
    assert "| steps | median ms | min ms |" in md and m["cpu"] in md


def test_worker_processes_measure_memory(presets, tmp_path: Path) -> None:
    """The real path: a fresh process per measurement, with the high-water mark reset after loading."""
    assert main(["benchmark", "--output", str(tmp_path), "--presets", presets["tiny_wta"], "--sizes", "64x48",
                 "--runs", "1", "--warmup", "0", "--threads", "1", "--no-scaling", "--cold-start", "none"]) == 0
    report = json.loads((tmp_path / "benchmark.json").read_text())
    (row,) = report["results"]
    assert row["hwm_reset"] and row["baseline_rss_mb"] > 50  # torch is imported before the baseline
    assert row["peak_mb"] == pytest.approx(row["model_mb"] + row["inference_peak_mb"], abs=0.2)
    assert row["peak_mb"] > 0 and "scaling" not in report
    assert report["sgbm"][0]["median_ms"] > 0 and "ratio_vs_sgbm" in row


def test_a_failing_preset_is_reported_not_fatal(presets, tmp_path: Path) -> None:
    broken = tmp_path / "broken.yaml"
    broken.write_text(yaml.safe_dump({"name": "broken", "method": "wta", "weights": "missing.pt",
                                      "cost_network": {"kind": "mccnn_fast"}}))
    assert main(["benchmark", "--output", str(tmp_path), "--presets", str(broken), "--sizes", "64x48",
                 "--runs", "1", "--warmup", "0", "--no-scaling", "--in-process", "--cold-start", "none"]) == 0
    (row,) = json.loads((tmp_path / "benchmark.json").read_text())["results"]
    assert "missing.pt" in row["error"]
    assert "error:" in (tmp_path / "benchmark.md").read_text()


def test_bad_arguments_are_one_line_errors(tmp_path: Path, capsys) -> None:
    assert main(["benchmark", "--output", str(tmp_path), "--sizes", "640by480"]) == 2
    assert "WIDTHxHEIGHT" in capsys.readouterr().err
    assert main(["benchmark", "--output", str(tmp_path), "--presets", "no_such_preset"]) == 2
    assert "no_such_preset" in capsys.readouterr().err
    assert main(["benchmark", "--output", str(tmp_path), "--runs", "0"]) == 2


# -- helpers ---------------------------------------------------------------------------------------------------
def test_parse_sizes_and_ints() -> None:
    assert bench.parse_sizes("1242x375, 320x240,640x480") == [(320, 240), (640, 480), (1242, 375)]
    with pytest.raises(InputError, match="too small"):
        bench.parse_sizes("8x8")
    assert bench.parse_ints("32,64", "--disparities") == [32, 64]
    with pytest.raises(InputError):
        bench.parse_ints("32,x", "--disparities")


def test_default_presets_leave_out_the_paper_configurations() -> None:
    default = bench.select_presets(None)
    everything = bench.select_presets("all")
    assert "default" in default and not any(n.startswith("paper_") for n in default)
    assert {"paper_kitti", "paper_sceneflow"} <= set(everything)
    assert bench.select_presets("paper_kitti") == ["paper_kitti"]


def test_plan_is_size_major_and_paper_presets_get_their_own_sizes() -> None:
    plan = bench.preset_plan(["a", "paper_x"], [(320, 240), (640, 480)], [(96, 64)])
    assert plan == [("paper_x", (96, 64)), ("a", (320, 240)), ("a", (640, 480))]


def test_fits_recover_known_laws() -> None:
    xs = [0.0768, 0.3072, 0.46575]
    assert bench.power_law_exponent(xs, [3 * x ** 1.5 for x in xs]) == pytest.approx(1.5, abs=1e-3)
    assert bench.power_law_exponent([1.0], [2.0]) is None
    assert bench.linear_slope([1, 2, 3, 4, 5], [10 + 7 * s for s in range(1, 6)]) == pytest.approx(7.0)


class _StubRunner:
    """Runner stand-in: latency proportional to the pixel count (1 ms per 100 px), no processes."""

    def __init__(self, max_run_s: float) -> None:
        self.args = argparse.Namespace(max_run_s=max_run_s)
        self.jobs: list[dict] = []

    def run(self, job: dict, label: str) -> dict:
        self.jobs.append(job)
        ms = job["width"] * job["height"] / 100.0
        return {"median_ms": ms, "min_ms": ms, "runs": 1, "max_disparity": 16}


class _StubSGBM:
    def get(self, size, max_disparity) -> dict:
        return {"median_ms": 2.0}


def test_sizes_whose_extrapolated_run_is_too_long_are_skipped() -> None:
    runner = _StubRunner(max_run_s=2.0)  # 320x240 -> 768 ms; 640x480 -> ~3.1 s > 2 s: skipped
    rows = bench.measure_presets(runner, _StubSGBM(), [("a", (320, 240)), ("a", (640, 480))])
    assert [j["width"] for j in runner.jobs] == [320]
    assert rows[0]["ratio_vs_sgbm"] == pytest.approx(384.0) and "about 3 s" in rows[1]["skipped"]
    # the estimate also uses rows measured earlier (the smallest size is measured before the sweeps)
    later = bench.measure_presets(_StubRunner(2.0), _StubSGBM(), [("a", (640, 480))], earlier=rows[:1])
    assert "skipped" in later[0]
    unlimited = bench.measure_presets(_StubRunner(0.0), _StubSGBM(), [("a", (320, 240)), ("a", (640, 480))])
    assert all("median_ms" in r for r in unlimited)


def test_resolution_sweep_fills_in_sizes_the_table_skipped() -> None:
    rows = [{"model": "a", "preset": "a", "size": "640x480", "width": 640, "height": 480, "skipped": "too slow"}]
    runner = _StubRunner(max_run_s=2.0)
    res = bench.resolution_scaling(runner, _StubSGBM(), rows, "a", [(320, 240), (640, 480)])
    assert [j["width"] for j in runner.jobs] == [320, 640]
    assert rows[0]["median_ms"] == 3072.0 and rows[0]["ratio_vs_sgbm"] == pytest.approx(1536.0)
    assert len(rows) == 1  # 320x240 was not in the table: only in the sweep
    assert res["exponent"] == pytest.approx(1.0)  # the stub's latency is linear in pixels
    assert [p["ms_per_megapixel"] for p in res["points"]] == [10000.0, 10000.0]
    # the sweep's own cap: 3x --max-run-s (here 1.5 s < the 3.1 s a 640x480 run would take)
    capped = _StubRunner(max_run_s=0.5)
    res = bench.resolution_scaling(capped, _StubSGBM(), [], "a", [(320, 240), (640, 480)])
    assert [j["width"] for j in capped.jobs] == [320] and len(res["points"]) == 1


def test_time_limit_skips_the_remaining_measurements() -> None:
    args = argparse.Namespace(max_minutes=1e-9, in_process=True, runs=1, warmup=0, budget_s=1.0, threads=1,
                              device="cpu", precision="auto", job_timeout=10.0)
    runner = bench.Runner(args)
    assert "time limit" in runner.run({"kind": "sgbm"}, "x")["skipped"]
    # the SGBM reference of a measurement already made is exempt
    done = runner.run({"kind": "sgbm", "width": 64, "height": 48, "max_disparity": 16}, "x", exempt=True)
    assert done["median_ms"] > 0


def test_time_runs_counts_warmup_runs_and_budget() -> None:
    calls = []
    times, outs = time_runs(lambda: calls.append(1) or len(calls), runs=3, warmup=2, budget_s=100.0)
    assert len(calls) == 5 and len(times) == 3 and outs == [3, 4, 5]
    calls.clear()
    times, _ = time_runs(lambda: calls.append(1), runs=5, warmup=0, budget_s=0.0)
    assert len(times) == 1  # budget spent after the first run, which always happens


def test_memory_probe_sees_an_allocation() -> None:
    probe = MemoryProbe()
    probe.start()
    keep = np.ones(16 * 2 ** 20, np.float64)  # 128 MiB, touched: the "model"
    probe.loaded()
    assert probe.hwm_reset
    scratch = np.ones(8 * 2 ** 20, np.float64)  # 64 MiB more during "inference"
    del scratch
    rep = probe.report()
    assert rep["model_mb"] == pytest.approx(128, abs=16)
    assert rep["inference_peak_mb"] == pytest.approx(64, abs=16)
    del keep


def test_cold_start_of_the_node_is_measured_over_dds(presets, tmp_path: Path, monkeypatch) -> None:
    """The node is started as a process: ready before its first disparity, and the first frame (after the
    warm-up) about as fast as the next ones."""
    monkeypatch.setenv("ROS_DOMAIN_ID", "88")
    assert main(["benchmark", "--output", str(tmp_path), "--presets", presets["tiny_wta"], "--sizes", "64x48",
                 "--runs", "1", "--warmup", "0", "--threads", "1", "--no-scaling", "--in-process",
                 "--cold-start", presets["tiny_wta"], "--cold-start-size", "128x96"]) == 0
    report = json.loads((tmp_path / "benchmark.json").read_text())
    (row,) = report["cold_start"]
    assert "error" not in row, row
    assert 0 < row["start_to_ready_s"] < row["start_to_first_disparity_s"] < 120
    assert row["first_frame_ms"] > 0 and row["next_frames_ms"] > 0
    assert row["first_frame_ms"] < 5 * row["next_frames_ms"] + 500  # warmed up: no compile on the first frame
    assert "## Cold start of stereo_node" in (tmp_path / "benchmark.md").read_text()


def test_the_steps_sweep_times_the_working_resolution_lrcr_where_a_preset_has_one():
    from lrcr_ros.bench.worker import recurrent_ms

    assert recurrent_ms({"lrcr": 5.0, "fine_lrcr": 400.0, "fine_lrcr_step_1": 100.0}) == 400.0
    assert recurrent_ms({"lrcr": 240.0, "lrcr_step_1": 48.0}) == 240.0
    assert recurrent_ms({"wta": 3.0}) == 0.0
