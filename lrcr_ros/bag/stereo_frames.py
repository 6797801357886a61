"""Stereo frames out of a bag: the topic flags, topic discovery, pairing left/right/ground truth by exact stamp.

Two passes over the bag: :func:`plan_frames` reads every header (stamps, sizes) and decides which frames exist,
which images have no partner and which ground truth does not fit, before any inference; :func:`iter_frames`
reads again and yields one :class:`Frame` at a time, so memory stays bounded by the bag's interleaving.
:func:`open_stream` does the opening, topic choice and planning bag_eval and bag_replay share.
"""
from __future__ import annotations

import argparse
import bisect
from collections.abc import Iterator
from pathlib import Path
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InputError
from ..ros.disparity_fields import StereoCalibration, calibration_for_images
from ..ros.image_codec import compressed_image_size, decode_image_message
from ..ros.rectify import Rectifier
from . import messages as M
from .bag_reader import BagSource, open_bag

GT_TYPES = (M.DISPARITY, M.IMAGE)


@dataclass(frozen=True)
class Topics:
    """The topics of one stereo stream in a bag; ``namespace`` is what precedes ``left/image_rect``."""

    left: str
    right: str
    left_info: str | None
    right_info: str | None
    gt: str | None
    namespace: str = ""

    def output(self, name: str) -> str:
        """Absolute name of one of the node's output topics in this stream's namespace."""
        return f"{self.namespace}/{name}"

    def as_dict(self) -> dict[str, str | None]:
        return {"left": self.left, "right": self.right, "left_info": self.left_info,
                "right_info": self.right_info, "gt": self.gt}


def add_topic_arguments(p: argparse.ArgumentParser) -> None:
    """The topic options of bag_eval and bag_replay."""
    p.add_argument("--left-topic", help="left image topic (default: the bag's .../left/image_rect)")
    p.add_argument("--right-topic", help="right image topic (default: the left one's right/image_rect sibling)")
    p.add_argument("--gt-topic", help="ground truth DisparityImage (default: .../gt/disparity if present)")
    p.add_argument("--left-info-topic", help="left camera_info (default: .../left/camera_info if present)")
    p.add_argument("--right-info-topic", help="right camera_info (default: .../right/camera_info if present)")
    p.add_argument("--rectify", action="store_true",
                   help="the images are raw (e.g. .../left/image_raw): rectify each pair by its camera_info (K, D, "
                        "R, P) first, as image_proc does")


def topic_args(args: argparse.Namespace) -> dict[str, Any]:
    """The parsed topic options as :func:`resolve_topics` takes them."""
    return {"left": args.left_topic, "right": args.right_topic, "gt": args.gt_topic,
            "left_info": args.left_info_topic, "right_info": args.right_info_topic, "rectify": args.rectify}


def _absolute(topic: str | None) -> str | None:
    if topic is None:
        return None
    topic = topic.strip()
    return topic if topic.startswith("/") else "/" + topic


def _sibling(topic: str, old: str, new: str) -> str | None:
    return topic[: -len(old)] + new if topic.endswith(old) else None


def _right_sibling(left: str) -> str | None:
    """``.../left/image_rect`` -> ``.../right/image_rect`` (also image_raw, and their ``/compressed``)."""
    for old, new in (("left/image_rect", "right/image_rect"), ("left/image_raw", "right/image_raw")):
        for suffix in ("", "/compressed"):
            right = _sibling(left, old + suffix, new + suffix)
            if right is not None:
                return right
    return None


def _transport_base(topic: str) -> str:
    """The image topic an image_transport topic belongs to: ``.../image_rect/compressed`` -> ``.../image_rect``."""
    return topic[: -len("/compressed")] if topic.endswith("/compressed") else topic


def resolve_topics(bag: BagSource, left: str | None = None, right: str | None = None, gt: str | None = None,
                   left_info: str | None = None, right_info: str | None = None) -> Topics:
    """Chosen topics, defaults found in the bag (``.../left/image_rect`` and its siblings); each missing or
    mistyped topic is one :class:`InputError` listing the bag's topics."""
    topics = bag.topics
    left, right, gt = _absolute(left), _absolute(right), _absolute(gt)
    left_info, right_info = _absolute(left_info), _absolute(right_info)
    if left is None:
        candidates = [t for t, m in topics.items() if t.endswith("left/image_rect") and m == M.IMAGE]
        if not candidates:  # only image_transport's compressed copy was recorded
            candidates = [t for t, m in topics.items()
                          if t.endswith("left/image_rect/compressed") and m == M.COMPRESSED_IMAGE]
        if not candidates:
            raise InputError(f"bag {bag.path} has no .../left/image_rect Image (or .../left/image_rect/compressed "
                             f"CompressedImage) topic; choose one with --left-topic (its topics: "
                             f"{bag.describe_topics()})")
        if len(candidates) > 1:
            raise InputError(f"bag {bag.path} has several left image topics ({', '.join(candidates)}); choose one "
                             "with --left-topic")
        left = candidates[0]
    if right is None:
        right = _right_sibling(left)
        if right is None:
            raise InputError(f"cannot guess the right topic of {left}; choose one with --right-topic")
    if left == right:
        raise InputError(f"--left-topic and --right-topic are both {left}: the left and right images must come "
                         "from two topics; give the right camera's with --right-topic")
    _require(bag, left, M.IMAGE_TYPES, "--left-topic")
    _require(bag, right, M.IMAGE_TYPES, "--right-topic")
    if topics[left] != topics[right]:
        raise InputError(f"{left} is {topics[left]} but {right} is {topics[right]}: choose left and right topics of "
                         "one transport (both raw or both compressed)")
    base = _transport_base(left)
    ns = next((base[: -len(end)] for end in ("/left/image_rect", "/left/image_raw") if base.endswith(end)), "")
    if gt is None:
        gt = f"{ns}/gt/disparity" if f"{ns}/gt/disparity" in topics else None
    if gt is not None:
        _require(bag, gt, GT_TYPES, "--gt-topic")
    infos = []
    for given, image, flag in ((left_info, left, "--left-info-topic"), (right_info, right, "--right-info-topic")):
        if given is not None:
            _require(bag, given, (M.CAMERA_INFO,), flag)
            infos.append(given)
            continue
        base = _transport_base(image)
        guess = base.rsplit("/", 1)[0] + "/camera_info" if "/" in base.strip("/") else None
        infos.append(guess if guess in topics and topics[guess] == M.CAMERA_INFO else None)
    return Topics(left, right, infos[0], infos[1], gt, ns)


def _require(bag: BagSource, topic: str, types: tuple[str, ...], flag: str) -> None:
    topics = bag.topics
    if topic not in topics:
        raise InputError(f"topic {topic} is not in bag {bag.path} (choose with {flag}); its topics: "
                         f"{bag.describe_topics()}")
    if topics[topic] not in types:
        raise InputError(f"topic {topic} in bag {bag.path} has type {topics[topic]}; expected "
                         f"{' or '.join(types)}")


# -- pass 1: the plan -----------------------------------------------------------------------------------------
@dataclass
class FramePlan:
    """Which frames a bag holds: ``stamps`` of complete left/right pairs (sorted), the images without partner,
    the ground truth and camera_info stamp each frame uses, sizes, and frames cut by ``max_frames``."""

    topics: Topics
    stamps: list[int] = field(default_factory=list)
    gt_stamp: dict[int, int] = field(default_factory=dict)
    left_info_stamp: dict[int, int] = field(default_factory=dict)
    right_info_stamp: dict[int, int] = field(default_factory=dict)
    sizes: dict[int, tuple[int, int]] = field(default_factory=dict)
    left_only: list[int] = field(default_factory=list)
    right_only: list[int] = field(default_factory=list)
    size_mismatch: list[int] = field(default_factory=list)
    duplicates: int = 0
    left_count: int = 0
    right_count: int = 0
    not_taken: int = 0
    rectify: bool = False  # the images are raw: each frame is rectified by its camera_info in pass 2
    log_times: dict[int, int] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        return {"paired": len(self.stamps), "left_images": self.left_count, "right_images": self.right_count,
                "left_without_partner": len(self.left_only), "right_without_partner": len(self.right_only),
                "left_without_partner_stamps": self.left_only[:50],
                "right_without_partner_stamps": self.right_only[:50],
                "left_right_size_mismatch": len(self.size_mismatch), "with_gt": len(self.gt_stamp),
                "duplicate_stamps": self.duplicates, "left_out_by_frames_limit": self.not_taken}


def _header_and_size(raw: bytes, msgtype: str) -> tuple[int, int, int]:
    """(stamp, height, width); a CompressedImage's size comes from its PNG or JPEG header, else from decoding it
    (one that does not decode is 0 x 0, and its frame fails in pass 2 with the decoder's message)."""
    msg = M.deserialize(raw, msgtype)
    if msgtype == M.COMPRESSED_IMAGE:
        size = compressed_image_size(msg.data)
        if size is None:
            try:
                size = decode_image_message(msg).pixels.shape[:2]
            except InputError:
                size = (0, 0)
        return M.stamp_ns(msg.header), int(size[0]), int(size[1])
    image = msg.image if msgtype == M.DISPARITY else msg
    return M.stamp_ns(msg.header), int(image.height), int(image.width)


def plan_frames(bag: BagSource, topics: Topics, max_frames: int | None = None) -> FramePlan:
    """Pass 1: pair left and right images by exact header stamp, attach ground truth (exact stamp) and
    camera_info (exact stamp, else the latest one before, else the first), check ground-truth sizes."""
    roles = {topics.left: "left", topics.right: "right"}
    types = {topics.left: bag.topics[topics.left], topics.right: bag.topics[topics.right]}
    for name, role, msgtype in ((topics.gt, "gt", None), (topics.left_info, "left_info", M.CAMERA_INFO),
                                (topics.right_info, "right_info", M.CAMERA_INFO)):
        if name is not None:
            roles[name] = role
            types[name] = msgtype or bag.topics[name]
    seen: dict[str, dict[int, tuple[int, int]]] = {r: {} for r in ("left", "right", "gt", "left_info",
                                                                   "right_info")}
    plan = FramePlan(topics)
    for topic, log_time, raw in bag.messages(set(roles)):
        role = roles[topic]
        try:
            stamp, h, w = _header_and_size(raw, types[topic])
        except Exception as exc:  # noqa: BLE001 - a message that does not deserialise as its type
            raise InputError(f"a message on {topic} does not deserialise as {types[topic]}: "
                             f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
        if stamp in seen[role]:
            plan.duplicates += role in ("left", "right")
            continue
        seen[role][stamp] = (h, w)
        if role == "left":
            plan.log_times[stamp] = log_time
    left, right = seen["left"], seen["right"]
    plan.left_count, plan.right_count = len(left), len(right)
    plan.left_only = sorted(set(left) - set(right))
    plan.right_only = sorted(set(right) - set(left))
    paired = sorted(set(left) & set(right))
    plan.size_mismatch = [s for s in paired if left[s] != right[s]]
    if max_frames is not None and max_frames >= 0:
        plan.not_taken = max(0, len(paired) - max_frames)
        paired = paired[:max_frames]
    plan.stamps = paired
    plan.sizes = {s: left[s] for s in paired}
    for stamp in paired:
        if stamp in seen["gt"]:
            if seen["gt"][stamp] != left[stamp] and left[stamp] != (0, 0):  # (0, 0): not decodable
                gh, gw = seen["gt"][stamp]
                h, w = left[stamp]
                raise InputError(f"ground truth on {topics.gt} at stamp {M.stamp_text(stamp)} is {gw}x{gh} but the "
                                 f"left image is {w}x{h}; the ground truth must be at the image's resolution")
            plan.gt_stamp[stamp] = stamp
    for role, target in (("left_info", plan.left_info_stamp), ("right_info", plan.right_info_stamp)):
        info_stamps = sorted(seen[role])
        for stamp in paired:
            if info_stamps:
                target[stamp] = _latest_at(info_stamps, stamp)
    return plan


def _latest_at(sorted_stamps: list[int], stamp: int) -> int:
    i = bisect.bisect_right(sorted_stamps, stamp)
    return sorted_stamps[i - 1] if i else sorted_stamps[0]


def open_stream(bag_path: str | Path, frames: int | None, rectify: bool = False, **topic_args: str | None
                ) -> tuple[BagSource, Topics, FramePlan]:
    """Open a bag, choose its topics and plan its frames (``rectify``: raw images, rectified by their
    camera_info in pass 2); :class:`InputError` when there is nothing to run."""
    if frames is not None and frames < 1:
        raise InputError(f"--frames must be at least 1, got {frames}")
    bag = open_bag(bag_path)
    try:
        topics = resolve_topics(bag, **topic_args)
        if rectify and not (topics.left_info and topics.right_info):
            raise InputError(f"--rectify needs the left and right camera_info of {topics.left} and {topics.right}; "
                             "none was found beside them: choose them with --left-info-topic / --right-info-topic")
        plan = plan_frames(bag, topics, frames)
        plan.rectify = rectify
    except BaseException:
        bag.close()
        raise
    if not plan.stamps:
        bag.close()
        raise InputError(f"bag {bag.path} has no left/right pair with equal header stamps on {topics.left} "
                         f"({plan.left_count} images) and {topics.right} ({plan.right_count} images)")
    return bag, topics, plan


# -- pass 2: the frames -------------------------------------------------------------------------------------
@dataclass
class Frame:
    """One synchronised stereo frame: pixels in their channel order, headers, calibration, ground truth."""

    index: int
    stamp: int
    left: np.ndarray
    right: np.ndarray
    channel_order: str
    left_frame_id: str
    right_frame_id: str
    calibration: StereoCalibration
    gt: np.ndarray | None = None
    gt_valid: np.ndarray | None = None
    error: str | None = None
    calibration_problem: str | None = None  # camera_info of another size: calibration is f = t = 0

    @property
    def has_gt(self) -> bool:
        return self.gt is not None


def iter_frames(bag: BagSource, plan: FramePlan) -> Iterator[Frame]:
    """Pass 2: each planned frame once, in bag order. A frame whose images cannot be decoded (unsupported
    encoding, truncated data, left/right size mismatch) comes with ``error`` set and no pixels."""
    t = plan.topics
    index_of = {s: i for i, s in enumerate(plan.stamps)}
    wanted_gt = set(plan.gt_stamp.values())
    wanted_info = {"left_info": set(plan.left_info_stamp.values()), "right_info": set(plan.right_info_stamp.values())}
    roles = {t.left: "left", t.right: "right"}
    for name, role in ((t.gt, "gt"), (t.left_info, "left_info"), (t.right_info, "right_info")):
        if name is not None:
            roles[name] = role
    gt_type = bag.topics.get(t.gt) if t.gt else None
    rectifier = Rectifier() if plan.rectify else None
    infos: dict[str, dict[int, Any]] = {"left_info": {}, "right_info": {}}
    pending: dict[int, dict[str, Any]] = {}
    done: set[int] = set()
    for topic, _log_time, raw in bag.messages(set(roles)):
        role = roles[topic]
        msgtype = gt_type if role == "gt" else (M.CAMERA_INFO if role.endswith("info") else bag.topics[topic])
        msg = M.deserialize(raw, msgtype)
        stamp = M.stamp_ns(msg.header)
        if role.endswith("info"):
            if stamp in wanted_info[role] and stamp not in infos[role]:
                infos[role][stamp] = msg
        elif stamp in index_of and stamp not in done and (role != "gt" or stamp in wanted_gt):
            entry = pending.setdefault(stamp, {})
            entry.setdefault(role, msg)
        for ready in [s for s, e in pending.items() if _complete(s, e, plan, infos)]:
            entry = pending.pop(ready)
            done.add(ready)
            yield _make_frame(index_of[ready], ready, entry, plan, infos, gt_type, rectifier)


def _complete(stamp: int, entry: dict[str, Any], plan: FramePlan, infos: dict[str, dict[int, Any]]) -> bool:
    if "left" not in entry or "right" not in entry:
        return False
    if stamp in plan.gt_stamp and "gt" not in entry:
        return False
    for role, table in (("left_info", plan.left_info_stamp), ("right_info", plan.right_info_stamp)):
        if stamp in table and table[stamp] not in infos[role]:
            return False
    return True


def _make_frame(index: int, stamp: int, entry: dict[str, Any], plan: FramePlan, infos: dict[str, dict[int, Any]],
                gt_type: str | None, rectifier: Rectifier | None = None) -> Frame:
    left_msg, right_msg = entry["left"], entry["right"]
    li = infos["left_info"].get(plan.left_info_stamp.get(stamp, -1))
    ri = infos["right_info"].get(plan.right_info_stamp.get(stamp, -1))
    frame = Frame(index, stamp, np.zeros((0, 0), np.uint8), np.zeros((0, 0), np.uint8), "gray",
                  left_msg.header.frame_id, right_msg.header.frame_id, StereoCalibration(0.0, 0.0))
    try:
        left = decode_image_message(left_msg)
        right = decode_image_message(right_msg)
    except InputError as exc:
        frame.error = str(exc)
        return frame
    if left.pixels.shape[:2] != right.pixels.shape[:2]:
        frame.error = (f"left and right images differ in size: {left.pixels.shape[1]}x{left.pixels.shape[0]} vs "
                       f"{right.pixels.shape[1]}x{right.pixels.shape[0]}")
        return frame
    if left.channel_order != right.channel_order:  # e.g. rgb8 and bgr8: bring the right one to the left's order
        right_pixels = right.pixels[:, :, ::-1] if right.pixels.ndim == 3 else right.pixels
    else:
        right_pixels = right.pixels
    left_pixels = left.pixels
    if rectifier is not None:
        try:
            left_pixels, right_pixels = rectifier("left", left_pixels, li), rectifier("right", right_pixels, ri)
        except InputError as exc:
            frame.error = f"cannot rectify: {exc}"
            return frame
    frame.left, frame.right, frame.channel_order = left_pixels, right_pixels, left.channel_order
    frame.calibration, frame.calibration_problem = calibration_for_images(li, ri, *left.pixels.shape[:2])
    if "gt" in entry and gt_type is not None:
        try:
            frame.gt, frame.gt_valid = M.decode_ground_truth(entry["gt"], gt_type)
        except InputError as exc:
            raise InputError(f"ground truth on {plan.topics.gt} at stamp {M.stamp_text(stamp)}: {exc}") from None
    return frame
