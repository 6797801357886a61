"""Camera-sized pairs over DDS to a live ``stereo_node``, with and without lrcr_ros's Fast DDS profile.

Starts ``stereo_node`` (``--model``) as its own process, publishes ``--pairs`` benchmark pairs of ``--size`` with
camera_info from this process, one after another (the next once the last is answered or ``--wait`` seconds
passed), and prints one JSON line: which pairs were answered and how long each took from publishing to its
disparity. ``--publisher`` / ``--node`` choose each side's Fast DDS setting (``auto``: lrcr_ros's profile,
``off``: Fast DDS's defaults, or a profiles file: ``LRCR_ROS_FASTDDS_PROFILE``'s values); ``--qos`` the inputs' reliability (``best_effort`` is SensorDataQoS, as camera
drivers publish, and the node's default ``input_qos``). docs/node.md, "Images over 512 KB on one host".

    .venv/bin/python scripts/fastdds_large_images.py --model fast --size 640x480 --qos best_effort \\
        --publisher off --node off
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="fast")
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--pairs", type=int, default=10)
    ap.add_argument("--qos", choices=("reliable", "best_effort"), default="reliable")
    ap.add_argument("--publisher", default="auto", help="auto, off or a Fast DDS profiles file")
    ap.add_argument("--node", default="auto", help="auto, off or a Fast DDS profiles file")
    ap.add_argument("--wait", type=float, default=5.0, help="seconds to wait for each pair's disparity")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--attention", action="store_true", help="the node also publishes attention (32FC1)")
    ap.add_argument("--domain-id", type=int, default=88)
    ap.add_argument("--discovery-range", default="LOCALHOST", choices=("LOCALHOST", "SUBNET"),
                    help="ROS_AUTOMATIC_DISCOVERY_RANGE of both processes")
    args = ap.parse_args()
    width, height = (int(v) for v in args.size.lower().split("x"))
    reliable = args.qos == "reliable"

    clean = {k: v for k, v in os.environ.items() if not k.startswith(("FASTRTPS_", "FASTDDS_"))}
    os.environ.clear()
    os.environ.update(clean, ROS_AUTOMATIC_DISCOVERY_RANGE=args.discovery_range,
                      LRCR_ROS_FASTDDS_PROFILE=args.publisher)
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    node_env = {**clean, "ROS_DOMAIN_ID": str(args.domain_id), "ROS_AUTOMATIC_DISCOVERY_RANGE": args.discovery_range,
                "LRCR_ROS_FASTDDS_PROFILE": args.node, "PYTHONUNBUFFERED": "1"}

    from lrcr_ros.bench.cold_start import _Probe, _stereo_messages, stop_process
    from lrcr_ros.bench.worker import benchmark_pair

    namespace = f"/lrcr_dds_check_{os.getpid()}"
    probe = _Probe(namespace, args.domain_id, reliable_inputs=reliable)  # applies the publisher's profile
    cmd = [sys.executable, "-m", "lrcr_ros", "stereo_node", "--ros-args", "-r", f"__ns:={namespace}",
           "-p", f"model:={args.model}", "-p", f"threads:={args.threads}", "-p", f"publish.attention:={str(args.attention).lower()}",
           "-p", f"input_qos:={'reliable' if reliable else 'sensor_data'}", "-p", "diagnostics_period:=0.1", "-p", f"warm_up_size:={args.size}"]
    log = tempfile.TemporaryFile("w+")
    node = subprocess.Popen(cmd, env=node_env, stdout=log, stderr=subprocess.STDOUT, text=True)
    try:
        start = time.perf_counter()
        while not probe.ready_for_pairs():
            if node.poll() is not None or time.perf_counter() - start > 120:
                log.seek(0)
                print(log.read()[-2000:], file=sys.stderr)
                return 1
            time.sleep(0.05)
        left, right = benchmark_pair(width, height)
        latencies: list[float | None] = []
        node_ms: list[float | None] = []
        for sec in range(1, args.pairs + 1):
            sent = probe.send(_stereo_messages(left, right, sec))
            got = probe.wait_answer(sec, args.wait)
            latencies.append(None if got is None else round((got - sent) * 1000.0))
            own = probe.node_latency_of(len([v for v in latencies if v is not None]), timeout=2.0) if got else None
            node_ms.append(None if own is None else round(own))
        time.sleep(1.5)  # the node checks for lost inputs once a second
        log.seek(0)
        lines = log.read().splitlines()
        transport = [ln.split("transport: ", 1)[1] for ln in lines if "transport: " in ln]
        warned = [ln for ln in lines if "512 KB" in ln]
        answered = [v for v in latencies if v is not None]
        print(json.dumps({"model": args.model, "size": args.size, "qos": args.qos, "publisher": args.publisher,
                          "node": args.node, "node_transport": transport[:1], "answered": len(answered),
                          "pairs": args.pairs, "ms": latencies, "node_ms": node_ms,
                          "late_over_1s": sum(v > 1000 for v in answered),
                          "node_warnings_naming_the_segment": len(warned), "first_warning": warned[:1]}))
        return 0
    finally:
        stop_process(node)
        probe.close()
        log.close()


if __name__ == "__main__":
    sys.exit(main())
