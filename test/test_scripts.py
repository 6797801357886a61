"""The measurement scripts under scripts/ run and print what they promise."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def test_synthetic_input_errors_reports_each_scene_kind():
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "synthetic_input_errors.py"), "--size", "48x96",
                           "--pairs", "2", "--set", "photo_texture_fraction=1.0"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "48x96, 2 pairs, {'photo_texture_fraction': 1.0}:" in proc.stdout
    assert "without a match" in proc.stdout and ">2 px: visible" in proc.stdout


def test_small_images_reports_each_model_shipped_and_held_at_its_scale():
    import json

    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "small_images.py"), "--sizes", "128x86,96x64",
                           "--runs", "1"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = [json.loads(line) for line in proc.stdout.splitlines()]
    assert [r["size"] for r in rows] == ["128x86", "96x64"]
    for row in rows:
        assert (row["default"]["working_scale"], row["default held"]["working_scale"]) == (1.0, 0.75)
        assert (row["fast"]["working_scale"], row["fast held"]["working_scale"]) == (1.0, 0.5)
        assert all(0 <= row[k]["bad2"] <= 100 for k in ("default", "default held", "fast", "fast held", "sgbm"))


def _eval_sets() -> dict[str, list[str]]:
    """scripts/eval_sets.sh read by bash: set name -> its `evaluate` arguments, in the file's order."""
    proc = subprocess.run(["bash", "-c", 'source scripts/eval_sets.sh; for n in "${EVAL_SETS[@]}"; do '
                           'echo "$n ${EVAL_ARGS[$n]}"; done'], cwd=ROOT, capture_output=True, text=True, check=True)
    return {line.split()[0]: line.split()[1:] for line in proc.stdout.splitlines()}


def test_shell_scripts_parse():
    for script in sorted((ROOT / "scripts").glob("*.sh")):
        proc = subprocess.run(["bash", "-n", str(script)], capture_output=True, text=True)
        assert proc.returncode == 0, f"{script.name}: {proc.stderr}"


def test_every_evaluation_set_is_a_valid_evaluate_command():
    import argparse

    from lrcr_ros.eval import evaluate

    sets = _eval_sets()
    assert list(sets) == ["motorcycle", "motorcycle_raw", "synthetic", "synthetic_raw", "synthetic_photo",
                          "synthetic_photo_raw"]
    for name, args in sets.items():
        parser = argparse.ArgumentParser()
        evaluate.add_arguments(parser)
        parsed = parser.parse_args([*args, "--output", "x"])
        assert parsed.dataset == name.split("_")[0]
        assert (parsed.postprocess == "none") == name.endswith("_raw"), name
        assert parsed.synthetic_settings == (["photo_texture_fraction=1.0"] if "_photo" in name else []), name


def test_seed_study_refuses_an_unknown_set_before_training(tmp_path):
    # PY=false: had it started training, it would fail with 1, not 2
    proc = subprocess.run(["bash", str(ROOT / "scripts" / "seed_study.sh"), str(tmp_path / "out")],
                          env={"PATH": "/usr/bin:/bin", "PY": "false", "SETS": "synthetic nonsense"},
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "unknown evaluation set nonsense" in proc.stderr and "synthetic_raw" in proc.stderr
    assert not (tmp_path / "out").exists()


def run_pairs_script(script: str, folder) -> list[dict]:
    """``scripts/SCRIPT`` on two fixture pairs written into ``folder``: its JSON lines, one per variant."""
    import json

    from pairs_fixture import write_pair

    for seed in (1, 2):
        write_pair(folder / f"pair{seed}", seed)
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / script), str(folder)],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return [json.loads(line) for line in proc.stdout.splitlines()]


def test_refinement_vs_lr_fill_reports_four_variants(tmp_path):
    rows = run_pairs_script("refinement_vs_lr_fill.py", tmp_path)
    names = [next(iter(r)) for r in rows]
    assert names == [f"lr_check={c} steps={s}" for c in (True, False) for s in (0, 5)]
    for r in rows:
        (v,) = r.values()
        assert set(v["pairs"]) == {"pair1", "pair2"} and 0 <= v["geometric_mean"] <= 100
    assert rows[0] != rows[2]  # the fill changes the output


def test_coarse_oracle_reports_every_variant_and_its_steps0_is_the_pipelines(tmp_path):
    import numpy as np

    from lrcr_ros.data.pairs import PairFolder
    from lrcr_ros.eval.pairs import PairsRow
    from lrcr_ros.pipeline import StereoPipeline

    rows = {k: v for line in run_pairs_script("coarse_oracle.py", tmp_path) for k, v in line.items()}
    assert list(rows)[:2] == ["steps=0", "oracle"] and len(rows) == 7
    # its steps=0 row is what the pipeline itself gives at --steps 0
    folder = PairFolder(tmp_path)
    domains = folder.domains()
    row = PairsRow("steps0")
    for i in range(len(folder)):
        s = folder[i]
        pred = StereoPipeline.from_model("default", max_disparity=int(s.max_disparity), steps=0)(
            s.left, s.right, right_view=False).disparity
        row.record(s.name, domains[s.name], pred, s.disparity, s.valid, 0.0)
    assert rows["steps=0"]["geometric_mean"] == round(row.domain_geometric_mean(domains), 3)
    # the truth as the coarse disparity helps on these synthetic pairs (without the fill's overwriting)
    assert rows["oracle radius=0 no fill"]["geometric_mean"] < rows["steps=0 no fill"]["geometric_mean"]
    assert np.isfinite([v["geometric_mean"] for v in rows.values()]).all()


def test_wide_ranges_runs_a_pair_enlarged_past_256_at_its_range_and_at_256_and_motorcycle(tmp_path):
    import json

    from pairs_fixture import write_pair

    gt = write_pair(tmp_path / "mb_pair", 1)
    factor = 12.0
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "wide_ranges.py"), "--root", str(tmp_path),
                           "--pairs", f"mb_pair:{factor}", "--models", "fast", "--threads", "1",
                           "--motorcycle-ranges", "96"],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    row, motorcycle = [json.loads(line) for line in proc.stdout.splitlines()]
    reach = row["range"]  # the enlarged truth's largest + 8, rounded up to 16 (nearest-neighbour enlarging)
    assert 256 < reach <= np.ceil((np.nanmax(gt) * factor + 8) / 16) * 16
    assert row["size"] == "1152x576" and row["domain"] == "middlebury"
    assert row["fast@256"]["working_scale"] == 0.5
    assert row[f"fast@{reach}"]["working_scale"] == 0.5  # every range at the preset's scale
    assert all(0 <= row[k] <= 100 for k in ("sgbm@256", f"sgbm@{reach}"))
    assert motorcycle["pair"] == "motorcycle" and motorcycle["range"] == 96
    assert 0 < motorcycle["fast"]["error"] < 30 and 0 < motorcycle["sgbm"] < 30  # Motorcycle bad-2: about 9-12


def test_ship_fine_run_copies_a_runs_checkpoint_logs_and_curves_and_refuses_a_run_without_a_best(tmp_path):
    """scripts/ship_fine_run.sh (what train_fine.sh and train_fine_ablations.sh ship with)."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "log.csv").write_text("iteration,loss,val_geo,val_geo_steps0,seconds\n0,,3.5,3.5,\n250,2.0,3.4,3.5,80\n")
    for name, text in (("config.json", "{}"), ("best.json", '{"iteration": 250}'), ("best.pt", "weights"),
                       ("resume.pt", "state")):
        (run / name).write_text(text)
    script = ('source scripts/ship_fine_run.sh && ship_fine_run "$1" "$2/w.pt" "$2/logs" "a title" resume.pt '
              '&& ship_fine_run "$1/missing" "$2/w2.pt" "$2/logs2" title')
    proc = subprocess.run(["bash", "-c", script, "_", str(run), str(tmp_path)], capture_output=True, text=True,
                          timeout=120, cwd=ROOT, env={"PATH": "/usr/bin:/bin", "PY": sys.executable})
    assert proc.returncode == 1 and "missing/best.pt yet" in proc.stderr
    assert (tmp_path / "w.pt").read_text() == "weights" and not (tmp_path / "w2.pt").exists()
    assert sorted(p.name for p in (tmp_path / "logs").iterdir()) == [
        "best.json", "config.json", "curves.png", "log.csv", "resume.pt"]


def test_fastdds_large_images_reports_each_pair(tmp_path):
    import json

    from ros_harness import ros_env, write_tiny_preset

    env = ros_env(73)
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "fastdds_large_images.py"),
                           "--model", str(write_tiny_preset(tmp_path)), "--size", "320x240", "--pairs", "2",
                           "--qos", "best_effort", "--threads", "1", "--domain-id", "73"],
                          capture_output=True, text=True, timeout=300, env=env, cwd=str(tmp_path))
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert (result["answered"], result["pairs"], result["publisher"], result["node"]) == (2, 2, "auto", "auto")
    assert len(result["ms"]) == 2 and result["node_transport"][0].startswith("Fast DDS profile ")


def test_edge_median_sweep_reproduces_the_pipelines_filter_and_prints_each_setting(tmp_path):
    import importlib.util

    from pairs_fixture import write_pair

    from lrcr_ros.data.pairs import PairFolder
    from lrcr_ros.pipeline import StereoPipeline

    write_pair(tmp_path / "mb_pair", 1)
    write_pair(tmp_path / "sceneflow_pair", 2)
    script = ROOT / "scripts" / "edge_median_sweep.py"
    proc = subprocess.run([sys.executable, str(script), "--root", str(tmp_path), "--settings", "7:1:0.05,3:1:0.1",
                           "--threads", "1"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = [line for line in proc.stdout.splitlines() if line.startswith("| ") and "---" not in line]
    assert rows[0].startswith("| radius, edge px, sigma_i | geo | middlebury / sceneflow")
    assert [r.split(" | ")[0] for r in rows[1:]] == ["| none", "| 7, 1, 0.05", "| 3, 1, 0.1"]
    # the shipped setting applied to default's output with the filter off is default's own output
    spec = importlib.util.spec_from_file_location("edge_median_sweep", script)
    sweep = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(sweep)
    sample = PairFolder(tmp_path)[0]
    disp, guide = sweep.unfiltered("default", sample.left, sample.right, 32)
    shipped = StereoPipeline.from_model("default", max_disparity=32)(sample.left, sample.right, right_view=False)
    np.testing.assert_array_equal(sweep.edge_median(disp, guide, (7, 1.0, 0.05)), shipped.disparity)
    assert not np.array_equal(disp, shipped.disparity)


def test_full_res_refiner_probe_starts_at_defaults_output_and_scores_each_report(tmp_path):
    import re

    import yaml
    from pairs_fixture import write_pair

    from lrcr_ros.data.pairs import PairFolder
    from lrcr_ros.eval.pairs import headline_error
    from lrcr_ros.pipeline import StereoPipeline

    root = tmp_path / "pairs"
    write_pair(root / "mb_pair", 1)
    write_pair(root / "sceneflow_pair", 2)
    config = tmp_path / "probe.yaml"
    config.write_text(yaml.safe_dump({"data": {"real_pairs": {"names": ["mb_pair"]}},
                                      "validation_pairs": {"names": ["sceneflow_pair"]}}))
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "full_res_refiner_probe.py"), "--root", str(root),
                           "--config", str(config), "--variant", "plain", "--channels", "4", "--iterations", "4",
                           "--crop", "32", "--report-every", "2", "--threads", "1", "--cache", str(tmp_path / "c")],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    reports = re.findall(r"^iteration (\d+) .*validation ([\d.]+) .*Motorcycle bad-2 ([\d.]+)", proc.stdout, re.M)
    assert [int(r[0]) for r in reports] == [0, 2, 4]
    # iteration 0 is default's own output (the last convolution starts at zero)
    sample = PairFolder(root)[1]
    assert sample.name == "sceneflow_pair"
    pred = StereoPipeline.from_model("default", max_disparity=int(sample.max_disparity))(
        sample.left, sample.right).disparity
    assert float(reports[0][1]) == round(headline_error("sceneflow", pred, sample.disparity, sample.valid), 3)
    assert re.search(r"^training pairs: [\d.]+ before, [\d.]+ after$", proc.stdout, re.M)
