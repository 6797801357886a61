"""Markdown rendering of a benchmark report (the dict that ``benchmark.json`` holds)."""
from __future__ import annotations

from typing import Any


def _ms(v: float | None) -> str:
    if v is None:
        return "-"
    return f"{v:.1f}" if v < 100 else f"{v:.0f}"


def _mb(v: float | None) -> str:
    return "-" if v is None else f"{v:.0f}"


def _stages(stage_ms: dict[str, float]) -> str:
    order = ["preprocess", "features", "cost_volume", "aggregation", "wta", "pool", "lrcr", "fine_read_out", "lr_fill",
             "fine_lrcr", "postprocess"]
    keys = [k for k in order if k in stage_ms] + sorted(k for k in stage_ms if k not in order)
    return ", ".join(f"{k} {_ms(stage_ms[k])}" for k in keys)


def _ratio(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}x"


def machine_line(m: dict[str, Any]) -> str:
    load = m.get("load_average_start")
    load_end = m.get("load_average_end")
    return (f"{m.get('cpu')} ({m.get('cores')} cores, {m.get('memory_gb')} GB), {m.get('threads')} torch/OpenCV "
            f"threads, torch {m.get('torch')}, OpenCV {m.get('opencv')}, Python {m.get('python')}"
            + (f", GPU {m['cuda']}" if m.get("cuda") else "")
            + (f"; cost-network precision {m['precision']}" if m.get("precision") else "")
            + (f"; allocator {m['allocator']}" if m.get("allocator") else "")
            + (f"; load average {load[0]:.1f} at the start, {load_end[0]:.1f} at the end" if load and load_end
               else ""))


def results_table(rows: list[dict[str, Any]]) -> list[str]:
    lines = ["| preset | size | max disp. | runs | median ms | min ms | stages (median ms) | peak MB | "
             "model MB | SGBM ms | vs SGBM |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        name = r["preset"] + ("" if r.get("trained", True) else " (untrained)")
        if "skipped" in r or "error" in r:
            reason = f"skipped: {r['skipped']}" if "skipped" in r else f"error: {r['error']}"
            lines.append(f"| {name} | {r['size']} | | | {reason} | | | | | | |")
            continue
        steps = f", {r['steps_run']} steps" if r.get("learned") else ""
        lines.append(
            f"| {name} | {r['size']} | {r.get('max_disparity')} | {r['runs']} | **{_ms(r['median_ms'])}** | "
            f"{_ms(r['min_ms'])} | {_stages(r.get('stage_ms', {}))}{steps} | {_mb(r.get('peak_mb'))} | "
            f"{_mb(r.get('model_mb'))} | {_ms(r.get('sgbm_ms'))} | {_ratio(r.get('ratio_vs_sgbm'))} |")
    return lines


def scaling_section(s: dict[str, Any]) -> list[str]:
    lines: list[str] = ["## How the cost grows", ""]
    res = s.get("resolution")
    if res:
        head = f"Resolution (`{res['preset']}`)"
        if res.get("exponent") is not None:
            head += f": fastest run ~ pixels^{res['exponent']}"
        lines += [head, "", "| size | Mpx | median ms | min ms | min ms per Mpx | peak MB |",
                  "|---|---|---|---|---|---|"]
        lines += [f"| {p['size']} | {p['megapixels']:.3f} | {_ms(p['median_ms'])} | {_ms(p['min_ms'])} | "
                  f"{_ms(p['ms_per_megapixel'])} | {_mb(p.get('peak_mb'))} |" for p in res["points"]]
        lines.append("")
    disp = s.get("max_disparity")
    if disp:
        head = f"max_disparity (`{disp['preset']}` at {disp['size']})"
        if disp.get("exponent") is not None:
            head += f": fastest run ~ max_disparity^{disp['exponent']}"
        lines += [head, "", "| max disp. | median ms | min ms | volume + read-out ms | peak MB | SGBM ms | vs SGBM |",
                  "|---|---|---|---|---|---|---|"]
        for p in disp["points"]:
            if "error" in p:
                lines.append(f"| {p['max_disparity']} | error: {p['error']} | | | | | |")
            else:
                lines.append(f"| {p['max_disparity']} | {_ms(p['median_ms'])} | {_ms(p['min_ms'])} | "
                             f"{_ms(p['volume_ms'])} | {_mb(p.get('peak_mb'))} | {_ms(p.get('sgbm_ms'))} | "
                             f"{_ratio(p.get('ratio_vs_sgbm'))} |")
        lines.append("")
    steps = s.get("steps")
    if steps:
        if not steps.get("preset"):
            lines += [f"Steps: {steps.get('note')}", ""]
        elif steps.get("error"):
            lines += [f"Steps (`{steps['preset']}`): error: {steps['error']}", ""]
        else:
            lines += [f"Recurrent steps (`{steps['preset']}` at {steps['size']}, {steps['note']}, early exit off): "
                      f"{_ms(steps.get('lrcr_ms_per_step'))} ms of LRCR per extra step (slope of the fastest runs)",
                      "", "| steps | median ms | min ms | LRCR ms (median) | LRCR ms (min) |", "|---|---|---|---|---|"]
            lines += [f"| {p['steps']} | {_ms(p['median_ms'])} | {_ms(p['min_ms'])} | {_ms(p['lrcr_ms'])} | "
                      f"{_ms(p['lrcr_min_ms'])} |" for p in steps["points"]]
            lines.append("")
    return lines


def render_markdown(report: dict[str, Any]) -> str:
    st = report["settings"]
    lines = ["# Benchmark", "",
             f"`{report['command']}` ({report['created']}, {report.get('elapsed_s', 0):.0f} s)", "",
             f"Machine: {machine_line(report['machine'])}.", "",
             f"Inputs: {st['input']}. Latency: {st['latency']} ({st['runs']} runs at most, {st['warmup']} warm-up, "
             f"timed runs stop after {st['budget_s']:g} s). Memory: {st['memory']}. Reference: {st['sgbm']}. "
             "'vs SGBM' = preset latency / SGBM latency at the same size and disparity range.", ""]
    lines += results_table(report["results"])
    lines.append("")
    if report.get("scaling"):
        lines += scaling_section(report["scaling"])
    if report.get("cold_start"):
        lines += cold_start_section(report["cold_start"])
    return "\n".join(lines).rstrip() + "\n"


def cold_start_section(rows: list[dict[str, Any]]) -> list[str]:
    """Start-to-first-disparity of the node per preset."""
    from .cold_start import COLD_START_METHOD

    lines = ["## Cold start of stereo_node", "", f"{COLD_START_METHOD}.", "",
             "| model | size | start -> ready | start -> first disparity | first frame (ms) | next frames (ms) | "
             "first frame, node (ms) | next frames, node (ms) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['model']} | {r.get('size', '')} | failed: {r['error']} | | | | | |")
            continue
        ready = f"{r['start_to_ready_s']:.1f} s" if r.get("start_to_ready_s") is not None else "n/a"
        lines.append(f"| {r['model']} | {r['size']} | {ready} | {r['start_to_first_disparity_s']:.1f} s | "
                     f"{_ms(r['first_frame_ms'])} | {_ms(r.get('next_frames_ms'))} | "
                     f"{_ms(r.get('first_frame_node_ms'))} | {_ms(r.get('next_frames_node_ms'))} |")
    return lines + [""]
