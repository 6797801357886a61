"""Camera-sized images between processes on one host, over Fast DDS's shared-memory transport.

Fast DDS's default 512 KB segment loses best-effort samples larger than itself (2 of 10 640x480 pairs reached
the node here without lrcr_ros's profile, docs/node.md). The node loads ``config/dds/fastdds_large_images.xml``
by itself; a publisher that loads it too gets its 640x480 rgb8 pairs through SensorDataQoS, as a camera driver
publishes them. The publisher runs in a fresh process because Fast DDS reads its profiles file once per process.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from lrcr_ros.ros.fastdds_profile import PROFILE_ENV, USER_TRANSPORT_VARS

from ros_harness import PYTHON, REPO

DOMAIN_ID = 71
PAIRS = 6

PUBLISHER = r"""
import json, os, sys
sys.path.insert(0, {test_dir!r})
from pathlib import Path
from lrcr_ros.ros.fastdds_profile import PROFILES_FILE_VARS, apply_profile
choice = apply_profile()  # the camera driver's side, before its participant exists
from ros_harness import Tester, motorcycle_pair, ros_env, running_node, write_tiny_preset
folder = Path({folder!r})
tester = Tester({domain}, input_reliable=False)  # best effort, as camera drivers publish
node_env = ros_env({domain})
for var in PROFILES_FILE_VARS:
    node_env.pop(var, None)  # the node must choose its profile itself
pair = motorcycle_pair(480, 640)
answered, diag = 0, {{}}
try:
    with running_node(tester, folder, {{"model": str(write_tiny_preset(folder)), "threads": 1}}, {domain},
                      log_chars=2000, env=node_env) as node:
        for sec in range(1, {pairs} + 1):
            stamp = tester.send(pair, sec)
            try:
                tester.reply_to(stamp, timeout=8.0)
                answered += 1
            except AssertionError:
                pass
        diag = tester.latest_diagnostics()
        log = node.log()
finally:
    tester.close()
print("RESULT " + json.dumps({{"answered": answered, "publisher_profile": str(choice.path),
                               "node_profile": diag.get("fastdds_profile"),
                               "node_logged": "transport: Fast DDS profile" in log}}))
"""


def test_640x480_best_effort_pairs_reach_the_node(tmp_path):
    script = PUBLISHER.format(test_dir=str(Path(__file__).parent), folder=str(tmp_path), domain=DOMAIN_ID,
                              pairs=PAIRS)
    env = {k: v for k, v in os.environ.items() if k not in (*USER_TRANSPORT_VARS, PROFILE_ENV)}
    done = subprocess.run([PYTHON, "-c", script], cwd=str(tmp_path), env=env, capture_output=True, text=True,
                          timeout=240)
    lines = [ln for ln in done.stdout.splitlines() if ln.startswith("RESULT ")]
    assert done.returncode == 0 and lines, done.stdout[-3000:] + done.stderr[-3000:]
    result = json.loads(lines[-1][len("RESULT "):])
    ours = str((REPO / "config" / "dds" / "fastdds_large_images.xml").resolve())
    assert result["publisher_profile"] == ours
    assert result["node_profile"] == ours and result["node_logged"], result
    # without the profile 2 of 10 arrived; one loss in six is allowed, a segment overrun loses most
    assert result["answered"] >= PAIRS - 1, (result, done.stdout[-3000:])
    print(result, file=sys.stderr)
