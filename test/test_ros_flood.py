"""Flood: inputs ten times faster than stereo_node infers. Memory stays flat, the newest pairs are answered,
latency stays bounded (no queue builds up), and every synchronised pair is either published or counted as
dropped. Run with ``-s`` to see the measured numbers."""
from __future__ import annotations

import json
import os
import threading
import time

import pytest

from ros_harness import rss_kib, running_node

DOMAIN_ID = 44
H, W = 240, 320
FLOOD_SECONDS = float(os.environ.get("LRCR_FLOOD_SECONDS", "6"))


@pytest.fixture(scope="module")
def node(tmp_path_factory, tiny, tester):
    params = {"model": str(tiny), "threads": 1, "diagnostics_period": 0.25}
    with running_node(tester, tmp_path_factory.mktemp("flood"), params, DOMAIN_ID, log_chars=3000) as proc:
        yield proc


def counters(diag: dict[str, str]) -> dict[str, int]:
    keys = ("pairs_synchronised", "pairs_published", "pairs_dropped", "errors_total", "messages_unmatched")
    return {k: int(diag[k]) for k in keys}


def test_flood_keeps_memory_flat_and_answers_newest(node, tester, pair):
    # warm up: a few pairs one at a time give the node's steady-state memory and its inference time
    for sec in range(10, 15):
        tester.reply_to(tester.send(pair, sec), timeout=60)
    tester.wait_for(lambda: tester.diagnostics and int(tester.diagnostics[-1]["pairs_published"]) >= 5, 10,
                    "warm-up diagnostics")
    infer_s = float(tester.latest_diagnostics()["latency_ms_mean"]) / 1000.0
    period = max(infer_s / 10.0, 1.0 / 250.0)
    before = counters(tester.latest_diagnostics())

    samples: list[tuple[float, int]] = []
    stop = threading.Event()

    def sample() -> None:
        while not stop.is_set():
            samples.append((time.monotonic(), rss_kib(node.pid)))
            time.sleep(0.1)

    sampler = threading.Thread(target=sample, daemon=True)
    t0 = time.monotonic()
    sampler.start()
    sent = 0
    sec = 1000
    while time.monotonic() - t0 < FLOOD_SECONDS:
        tester.send(pair, sec)
        sent += 1
        sec += 1
        time.sleep(max(0.0, t0 + sent * period - time.monotonic()))
    flood_s = time.monotonic() - t0
    last_ns = (sec - 1) * 1_000_000_000
    tester.reply_to(last_ns, timeout=30)  # the most recent pair is answered
    time.sleep(1.0)
    stop.set()
    sampler.join()
    after = tester.wait_for(lambda: tester.diagnostics and int(tester.diagnostics[-1]["pairs_published"])
                            == before["pairs_published"] + len([m for m in tester.messages("disparity")
                                                                if m.header.stamp.sec >= 1000])
                            and tester.diagnostics[-1], 10, "final diagnostics")
    delta = {k: v - before[k] for k, v in counters(after).items()}

    outputs = [m.header.stamp.sec for m in tester.messages("disparity") if m.header.stamp.sec >= 1000]
    # RSS: before the flood, its plateau once the input rate is up (second 1..2), its last second, its peak
    baseline = samples[0][1]
    plateau = max(kib for t, kib in samples if 1.0 <= t - t0 < 2.0)
    end = max(kib for t, kib in samples if flood_s - 1.0 <= t - t0 <= flood_s)
    peak = max(kib for _, kib in samples)
    numbers = {"inference_ms": round(infer_s * 1000, 1), "input_rate_hz": round(sent / flood_s, 1),
               "flood_s": round(flood_s, 1), "pairs_sent": sent, "pairs_published": delta["pairs_published"],
               "pairs_dropped": delta["pairs_dropped"], "messages_unmatched": delta["messages_unmatched"],
               "latency_ms_max": float(after["latency_ms_max"]), "rss_mib_before": round(baseline / 1024, 1),
               "rss_mib_plateau": round(plateau / 1024, 1), "rss_mib_end": round(end / 1024, 1),
               "rss_mib_peak": round(peak / 1024, 1), "rss_samples": len(samples)}
    print("flood numbers:", json.dumps(numbers))
    print("rss MiB by second:", [round(max(k for t, k in samples if s <= t - t0 < s + 1) / 1024, 1)
                                 for s in range(int(flood_s + 1)) if any(s <= t - t0 < s + 1 for t, _ in samples)])

    assert node.alive(), node.log()
    assert sent / flood_s >= 5.0 / infer_s, "the test could not publish fast enough to flood the node"
    assert outputs == sorted(set(outputs)), "outputs must move forward in time (no stale queue)"
    assert outputs[-1] == sec - 1
    assert delta["pairs_dropped"] > 0
    assert delta["pairs_published"] < sent / 3  # the node served far fewer pairs than it was sent
    # every synchronised pair was either published or dropped (none is stuck in a queue)
    assert delta["pairs_synchronised"] == delta["pairs_published"] + delta["pairs_dropped"] + delta["errors_total"]
    assert delta["errors_total"] == 0
    # a pair waits for at most the one in progress: latency stays near 2 inference times, not growing
    assert float(after["latency_ms_max"]) < 4000.0 * infer_s + 500.0
    # flat: after the first second's step (allocator and DDS buffers at the higher rate) no further growth;
    # keeping every pair would add about 2 x 230 KB per pair sent (~40 MiB over this flood)
    assert (end - plateau) / 1024 < 20.0, f"RSS kept growing during the flood: {numbers}"
    assert (peak - baseline) / 1024 < 100.0, f"RSS rose too far during the flood: {numbers}"
