"""The ``bag_replay`` command: a bag's input topics over DDS into a live ``stereo_node``, its outputs recorded and
scored.

1. plan the bag's frames (as bag_eval), start ``stereo_node`` in ``--node-namespace`` (reliable inputs, right
   view and depth on) unless ``--use-running-node``, and wait until it is discovered: our four publishers
   matched by its subscriptions and its ``disparity`` publisher seen;
2. publish the bag's left/right images and camera_infos (the recorded CDR bytes: original stamps and frame ids)
   at the bag's pace times ``--rate-scale`` -- or, with ``--lockstep``, each frame once the previous one was
   answered -- while the node's outputs go into DIR/bag with their receive times;
3. score what came back exactly as bag_eval does, plus per-frame latency (the pair's last message published ->
   its disparity received) and the dropped frames (published, never answered: the node's newest-wins worker
   drops pairs that arrive while it is busy).
"""
from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import InputError
from . import messages as M
from .bag_reader import BagSource, open_bag
from .bag_writer import STORAGES, BagWriter
from .figures import pick_frames, write_figures
from .node_outputs import OUTPUT_TYPES
from .replay_dds import INPUT_ROLES, ReplayNode, StereoNodeProcess, replay_params, write_params_file
from .report import build_report, finish_run, print_summary, progress_bar
from .scoring import RunScores
from .staged_output import StagedOutput
from .stereo_frames import FramePlan, add_topic_arguments, iter_frames, open_stream, topic_args


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--bag", required=True, help="rosbag2 folder (mcap or sqlite3), or a single .mcap / .db3 file")
    p.add_argument("--output", required=True, help="folder for bag/ (the node's outputs), reports and figures")
    add_topic_arguments(p)
    p.add_argument("--rate-scale", type=float, default=1.0,
                   help="publish at the bag's rate times this (default 1; 0.5 = half speed)")
    p.add_argument("--lockstep", action="store_true",
                   help="publish each frame only after the previous one was answered (no drops; latency only)")
    p.add_argument("--node-namespace", help="namespace of the stereo node (default: the bag's, e.g. /robot/cam "
                   "for /robot/cam/left/image_rect)")
    p.add_argument("--use-running-node", action="store_true",
                   help="do not start a stereo_node: replay into the one already running in --node-namespace")
    p.add_argument("--model", default="default", help="preset, preset .yaml or .pt for the node bag_replay starts")
    p.add_argument("--steps", type=int, help="recurrent steps T of the started node")
    p.add_argument("--max-disparity", type=int, help="disparity range of the started node, 16..512 (default, fast, "
                                                     "WTA presets)")
    p.add_argument("--threads", type=int, help="torch CPU threads of the started node")
    p.add_argument("--device", default="cpu", help="device of the started node (cpu, cuda)")
    p.add_argument("--params-file", help="extra ROS params file for the started node (applied after ours)")
    p.add_argument("--frames", type=int, help="replay only the first N frames")
    p.add_argument("--figure-frames", help="comma-separated frame indices for the montage")
    p.add_argument("--no-sgbm", action="store_true", help="skip the StereoSGBM reference")
    p.add_argument("--startup-timeout", type=float, default=180.0,
                   help="seconds to wait for the node to be discovered (model loading included; default 180)")
    p.add_argument("--output-timeout", type=float, default=120.0,
                   help="seconds to wait for one answer (lockstep) or for the last answers (default 120)")
    p.add_argument("--storage", default="mcap", choices=STORAGES, help="storage of the recorded bag")
    p.add_argument("--overwrite", action="store_true", help="replace --output if it exists")


def wait_for_node(replay: ReplayNode, roles: tuple[str, ...], node: StereoNodeProcess | None, timeout: float) -> float:
    """Seconds until the node matched our publishers and offers ``disparity``; :class:`InputError` otherwise."""
    start = time.monotonic()
    while time.monotonic() - start < timeout:
        if node is not None and not node.alive():
            raise InputError(f"stereo_node exited (code {node.proc.returncode}) before it was ready; its log:\n"
                             f"{node.log_tail()}")
        if replay.matched(roles):
            time.sleep(0.5)  # let the reverse match (its publishers -> our subscriptions) settle too
            return time.monotonic() - start
        time.sleep(0.1)
    missing = [replay.pubs[r].topic_name for r in roles if replay.pubs[r].get_subscription_count() == 0]
    where = f"namespace {replay.namespace or '/'}"
    if node is None:
        needs = [hint for part, hint in (("/compressed", "image_transport:=compressed"), ("image_raw", "rectify:=true"))
                 if any(part in t for t in missing)]
        raise InputError(f"no running stereo_node found in {where} after {timeout:.0f} s (nothing subscribes to "
                         f"{', '.join(missing) or 'the inputs'} or publishes {replay.topic('disparity')}); start "
                         "one" + (f" with {' and '.join(needs)}" if needs else "")
                         + ", pass its --node-namespace, or leave out --use-running-node")
    raise InputError(f"the stereo_node bag_replay started was not ready after {timeout:.0f} s; its log:\n"
                     f"{node.log_tail()}")


class Playback:
    """Publishes the planned frames' input messages in bag order and keeps when each pair went out."""

    def __init__(self, replay: ReplayNode, bag: BagSource, plan: FramePlan, rate_scale: float, lockstep: bool,
                 output_timeout: float, alive: Callable[[], bool] = lambda: True) -> None:
        self.replay, self.bag, self.plan, self.alive = replay, bag, plan, alive
        self.rate_scale, self.lockstep, self.output_timeout = rate_scale, lockstep, output_timeout
        t = plan.topics
        self.roles = {t.left: "left", t.right: "right"}
        for name, role in ((t.left_info, "left_info"), (t.right_info, "right_info")):
            if name is not None:
                self.roles[name] = role
        self.wanted = {"left": set(plan.stamps), "right": set(plan.stamps),
                       "left_info": set(plan.left_info_stamp.values()),
                       "right_info": set(plan.right_info_stamp.values())}
        self.pair_time: dict[int, float] = {}
        self.skipped_waits = set(plan.size_mismatch)

    @property
    def input_roles(self) -> tuple[str, ...]:
        return tuple(r for r in INPUT_ROLES if r in self.roles.values())

    def run(self, bar: Any) -> None:
        sent: dict[int, set[str]] = {}
        start = first_log = None
        for topic, log_time, raw in self.bag.messages(set(self.roles)):
            if not self.alive():
                return
            role = self.roles[topic]
            msgtype = M.CAMERA_INFO if role.endswith("info") else self.bag.topics[topic]
            stamp = M.stamp_ns(M.deserialize(raw, msgtype).header)
            if stamp not in self.wanted[role] or role in sent.get(stamp, set()):
                continue
            if not self.lockstep:
                if start is None:
                    start, first_log = time.monotonic(), log_time
                delay = start + (log_time - first_log) / 1e9 / self.rate_scale - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            now = self.replay.publish(role, raw, msgtype)
            sent.setdefault(stamp, set()).add(role)
            if role in ("left", "right") and {"left", "right"} <= sent[stamp] and stamp not in self.pair_time:
                self.pair_time[stamp] = now
                bar.update(1)
                if self.lockstep and stamp not in self.skipped_waits:
                    self.replay.wait(lambda s=stamp: self.replay.answered(s) or not self.alive(),
                                     self.output_timeout)

    def drain(self) -> None:
        """Wait for the answers still coming: until every pair is answered or the node stays quiet."""
        rec = self.replay.received
        last_publish = max(self.pair_time.values(), default=time.monotonic())
        latencies = [rec.times["disparity"][s] - t for s, t in self.pair_time.items() if s in rec.times["disparity"]]
        quiet = min(self.output_timeout, max(10.0, 3.0 * max(latencies, default=0.0)))

        def done() -> bool:
            if not self.alive() or all(self.replay.answered(s) for s in self.pair_time):
                return True
            return time.monotonic() - max(last_publish, rec.last) > quiet

        self.replay.wait(done, self.output_timeout + quiet)
        # each answer's other outputs (attention, right/*, depth) follow its disparity: wait for those of every
        # answered stamp, on the topics the node has used at all
        def complete() -> bool:
            seen = [t for t, v in rec.times.items() if v]
            return all(s in rec.times[t] for t in seen for s in rec.times["disparity"])

        self.replay.wait(complete, 10.0)


def _model_info(model: str, running: bool, fields: dict[str, Any], max_disparity: int | None = None,
                steps: int | None = None) -> dict[str, Any]:
    info: dict[str, Any] = {"name": "(running stereo_node)", "description": "a node bag_replay did not start",
                            "learned": False, "max_disparity": None, "steps": None}
    if not running:
        from ..model.stereo_model import default_steps
        from ..presets import resolve_model

        preset = resolve_model(model)
        info.update(name=preset.name, description=preset.description or preset.name,
                    learned=preset.method == "lrcr", max_disparity=int(max_disparity or preset.max_disparity),
                    steps=(default_steps(preset) if steps is None else int(steps)) if preset.method == "lrcr" else 1)
    info.update(delta_d=fields.get("delta_d"), min_disparity=fields.get("min_disparity"),
                message_max_disparity=fields.get("max_disparity"))
    return info


def _outputs_by_stamp(bag: BagSource, topics: list[str], namespace: str):
    """A function stamp -> {output name: message} reading the recorded bag forward (bounded buffering)."""
    names = {f"{namespace}/{n}": n for n in topics}
    stream = iter(bag.messages(set(names)))
    buffer: dict[int, dict[str, Any]] = {}

    def fetch(stamp: int, need: set[str]) -> dict[str, Any]:
        while not need <= buffer.get(stamp, {}).keys():
            try:
                topic, _, raw = next(stream)
            except StopIteration:
                break
            name = names[topic]
            msg = M.deserialize(raw, OUTPUT_TYPES[name])
            buffer.setdefault(M.stamp_ns(msg.header), {}).setdefault(name, msg)
        return buffer.pop(stamp, {})

    return fetch


def score_replay(bag: BagSource, plan: FramePlan, recorded: Path, namespace: str, replay_rx: Any,
                 pair_time: dict[int, float], scores: RunScores) -> list[int]:
    """Score the recorded answers against the input bag's frames; returns the dropped stamps."""
    dropped: list[int] = []
    with open_bag(recorded) as out:
        fetch = _outputs_by_stamp(out, ["disparity", "attention"], namespace)
        for frame in iter_frames(bag, plan):
            if frame.stamp not in pair_time:
                continue
            if frame.error:
                scores.reject(frame, frame.error)
                continue
            if frame.stamp not in replay_rx.times["disparity"]:
                dropped.append(frame.stamp)
                continue
            need = {"disparity"} | ({"attention"} if frame.stamp in replay_rx.times["attention"] else set())
            got = fetch(frame.stamp, need)
            if "disparity" not in got:
                dropped.append(frame.stamp)
                continue
            disparity, _ = M.decode_disparity_message(got["disparity"])
            attention = M.decode_float_image(got["attention"]) if "attention" in got else None
            latency = (replay_rx.times["disparity"][frame.stamp] - pair_time[frame.stamp]) * 1000.0
            scores.add(frame, disparity, attention, latency_ms=round(latency, 2))
    return dropped


def replay_bag(bag_path: str | Path, output: str | Path, *, rate_scale: float = 1.0, lockstep: bool = False,
               node_namespace: str | None = None, use_running_node: bool = False, model: str = "default",
               steps: int | None = None, max_disparity: int | None = None, threads: int | None = None,
               device: str = "cpu",
               params_file: str | None = None, frames: int | None = None, figure_frames: str | None = None,
               sgbm: bool = True, startup_timeout: float = 180.0, output_timeout: float = 120.0,
               storage: str = "mcap", overwrite: bool = False, progress: bool = True, rectify: bool = False,
               **topics_given: str | None) -> dict[str, Any]:
    """Run bag_replay; returns the report (also written to ``output``). ``rectify``: the images are raw; the
    node rectifies them (``rectify: true``) and the scoring uses the same rectified frames."""
    if not rate_scale > 0:
        raise InputError(f"--rate-scale must be positive, got {rate_scale}")
    if params_file and not Path(params_file).is_file():
        raise InputError(f"--params-file {params_file} does not exist")
    if not use_running_node and not os.path.isfile(str(model)) and "/" in str(model):
        raise InputError(f"--model {model}: no such file")
    staged = StagedOutput(output, overwrite, "--output")
    with staged:
        bag, topics, plan = open_stream(bag_path, frames, rectify, **topics_given)
        with bag:
            namespace = M.namespace(node_namespace if node_namespace is not None else topics.namespace)
            staged.work.mkdir(parents=True)
            recorded = staged.work / "bag"
            node = None
            writer = BagWriter(recorded, storage)
            compressed = bag.topics[topics.left] == M.COMPRESSED_IMAGE
            replay = ReplayNode(namespace, writer, compressed=compressed, raw_images=plan.rectify)
            playback = Playback(replay, bag, plan, rate_scale, lockstep, output_timeout,
                                alive=lambda: node is None or node.alive())
            try:
                if not use_running_node:
                    params = write_params_file(staged.work / "stereo_node_params.yaml",
                                               replay_params(str(Path(model).absolute()) if os.path.isfile(model)
                                                             else model, steps, threads, device,
                                                             max_disparity=max_disparity,
                                                             use_camera_info=bool(topics.left_info and
                                                                                  topics.right_info),
                                                             warm_up_size=plan.sizes.get(plan.stamps[0])
                                                             if plan.stamps else None, compressed=compressed,
                                                             rectify=plan.rectify))
                    node = StereoNodeProcess(params, namespace, staged.work / "stereo_node.log", params_file)
                ready_s = wait_for_node(replay, playback.input_roles, node, startup_timeout)
                start = time.perf_counter()
                with progress_bar(len(plan.stamps), progress, "bag_replay") as bar:
                    playback.run(bar)
                    playback.drain()
                wall = time.perf_counter() - start
                if node is not None and not node.alive():
                    raise InputError(f"stereo_node exited during the replay (code {node.proc.returncode}); its "
                                     f"log:\n{node.log_tail()}")
            finally:
                replay.close()
                writer.close()
                if node is not None:
                    node.stop()
            rx = replay.received
            if not rx.times["disparity"]:
                tail = f"; its log:\n{node.log_tail()}" if node is not None else ""
                if node is None and not (topics.left_info and topics.right_info):
                    tail = ("; the bag has no camera_info, so a running node needs use_camera_info:=false to answer "
                            "without calibration")
                raise InputError(f"the stereo_node answered none of the {len(playback.pair_time)} frames published "
                                 f"to {replay.pubs['left'].topic_name}{tail}")
            fields = next(iter(rx.fields.values()))
            scores = RunScores(float(fields["max_disparity"]), pick_frames(figure_frames, len(plan.stamps)), sgbm)
            dropped = score_replay(bag, plan, recorded, namespace, rx, playback.pair_time, scores)
            figures = write_figures(staged.work, scores.figure_frames, scores.frames, scores.max_disparity)
            extra = {"published": len(playback.pair_time), "answered": len(rx.times["disparity"]),
                     "dropped": [M.stamp_text(s) for s in dropped],
                     "outputs_received": {t: len(v) for t, v in rx.times.items() if v}}
            notes = [f"node {'started by bag_replay' if node else 'already running'} in namespace "
                     f"{namespace or '/'}, discovered after {ready_s:.1f} s; "
                     + ("lockstep publishing" if lockstep else f"published at {rate_scale:g} x the bag's rate")]
            report = build_report("bag_replay", bag, plan, scores,
                                  _model_info(model, use_running_node, fields, max_disparity, steps), wall, extra,
                                  notes)
        node_log = str(staged.final / "stereo_node.log") if node is not None else None
        return finish_run(report, staged, figures, {"node_log": node_log})


def run(args: argparse.Namespace) -> int:
    report = replay_bag(args.bag, args.output, rate_scale=args.rate_scale, lockstep=args.lockstep,
                        node_namespace=args.node_namespace, use_running_node=args.use_running_node,
                        model=args.model, steps=args.steps, max_disparity=args.max_disparity,
                        threads=args.threads, device=args.device,
                        params_file=args.params_file, frames=args.frames, figure_frames=args.figure_frames,
                        sgbm=not args.no_sgbm, startup_timeout=args.startup_timeout,
                        output_timeout=args.output_timeout, storage=args.storage, overwrite=args.overwrite,
                        progress=True, **topic_args(args))
    print_summary(report, Path(args.output))
    f = report["frames"]
    lat = report["timings"].get("latency_ms")
    print(f"  replay:     {f['published']} frames published, {f['answered']} answered, {len(f['dropped'])} dropped"
          + (f"; latency mean {lat['mean']:.0f} ms, p90 {lat['p90']:.0f} ms" if lat else ""))
    return 0
