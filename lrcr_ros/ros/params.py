"""The stereo node's ROS parameters: names, defaults, descriptions, ranges, and which ones change live.

:data:`STATIC_PARAMS` are read once at start-up (read-only afterwards). :func:`live_params` are declared after
the model is loaded (their defaults come from the preset) and take effect on the next pair when set.
Names are stable: ``config/stereo_node.yaml``, docs/node.md and the bag tools use them.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from ..errors import InputError
from ..model.postprocess import LR_FILLS
from ..model.precision import PRECISION_HELP, PRECISIONS
from ..presets import RANGE_LIMITS

INPUT_QOS_CHOICES = ("sensor_data", "reliable")
IMAGE_TRANSPORTS = ("raw", "compressed")


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter. ``int_range`` / ``float_range`` are inclusive; ``choices`` for strings."""

    name: str
    default: Any
    description: str
    live: bool = False
    int_range: tuple[int, int] | None = None
    float_range: tuple[float, float] | None = None
    choices: tuple[str, ...] | None = None

    def check(self, value: Any) -> str | None:
        """Why ``value`` is not acceptable (None when it is); ranges are also enforced by rclpy."""
        if self.choices is not None and value not in self.choices:
            return f"parameter {self.name!r} must be one of {', '.join(self.choices)}; got {value!r}"
        if self.int_range is not None and not self.int_range[0] <= int(value) <= self.int_range[1]:
            return f"parameter {self.name!r} must be in {self.int_range[0]}..{self.int_range[1]}; got {value}"
        if self.float_range is not None and not self.float_range[0] <= float(value) <= self.float_range[1]:
            return f"parameter {self.name!r} must be in [{self.float_range[0]}, {self.float_range[1]}]; got {value}"
        return None


STATIC_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("model", "default", "preset name (default, fast, mccnn_wta, ...), a preset .yaml file or a .pt "
              "checkpoint"),
    ParamSpec("device", "cpu", "torch device: cpu, cuda or cuda:N"),
    ParamSpec("max_disparity", 0, "disparity search range in input pixels, 16..512; 0 keeps the model's "
              "(default, fast and the WTA presets take any range; the paper presets keep theirs)",
              int_range=(0, RANGE_LIMITS[1])),
    ParamSpec("threads", 0, "torch CPU threads; 0 keeps torch's default", int_range=(0, 256)),
    ParamSpec("precision", "auto", PRECISION_HELP, choices=PRECISIONS),
    ParamSpec("input_scale", 1.0, "downscale factor applied to the input images before inference; outputs are "
              "upsampled back to the input size", float_range=(0.1, 1.0)),
    ParamSpec("warm_up_size", "640x480", "WIDTHxHEIGHT of the seeded pair the model runs once before the inputs "
              "are subscribed; the camera's size makes the first frame as fast as the next ones; empty: a small "
              "pair (faster start, slower first frame)"),
    ParamSpec("input_qos", "sensor_data", "QoS of the input subscriptions: sensor_data (best effort, REP 2003) "
              "or reliable", choices=INPUT_QOS_CHOICES),
    ParamSpec("image_transport", "raw", "how the images come, as image_transport names it: raw (sensor_msgs/Image "
              "on left/image_rect) or compressed (sensor_msgs/CompressedImage, JPEG or PNG, on "
              "left/image_rect/compressed after remapping the base topic)", choices=IMAGE_TRANSPORTS),
    ParamSpec("output_qos_depth", 2, "history depth of the (reliable) output publishers", int_range=(1, 5)),
    ParamSpec("use_camera_info", True, "pair each image pair with the left and right camera_info of its stamp "
              "(nothing is published until they come); false: no camera_info, disparity with f = t = 0, no "
              "depth or points2"),
    ParamSpec("rectify", False, "rectify the images with their camera_info (K, D, R, P; plumb_bob, "
              "rational_polynomial or equidistant) before matching, as image_proc does; the image inputs are then "
              "left/image_raw and right/image_raw"),
    ParamSpec("approximate_sync", False, "pair inputs whose stamps differ by up to "
              "approximate_sync_tolerance_seconds instead of requiring equal stamps"),
    ParamSpec("approximate_sync_tolerance_seconds", 0.01, "largest stamp difference of an approximate set "
              "(keep it below half the frame period)", float_range=(0.0, 1.0)),
    ParamSpec("queue_size", 5, "messages kept per input while waiting for their partners", int_range=(1, 100)),
    ParamSpec("publish.attention", True, "publish the left attention map on 'attention'"),
    ParamSpec("publish.right", False, "also publish 'right/disparity' and 'right/attention'"),
    ParamSpec("publish.depth", False, "publish 'depth' (32FC1 metres, NaN where unknown)"),
    ParamSpec("publish.points2", False, "publish 'points2' (PointCloud2 xyz + intensity)"),
    ParamSpec("diagnostics_period", 1.0, "seconds between /diagnostics messages", float_range=(0.05, 60.0)),
    ParamSpec("silent_input_timeout", 5.0, "warn when an input topic has been silent this many seconds",
              float_range=(0.5, 3600.0)),
)


def parse_size(text: str, name: str = "warm_up_size") -> tuple[int, int] | None:
    """``"640x480"`` -> (height 480, width 640); ``""`` -> None; anything else one :class:`InputError`."""
    if not text.strip():
        return None
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"parameter {name!r} must be WIDTHxHEIGHT (e.g. 640x480) or empty; got {text!r}") from None
    if not (16 <= width <= 8192 and 16 <= height <= 8192):
        raise InputError(f"parameter {name!r}: {text!r} is outside 16x16..8192x8192")
    return height, width


def live_params(steps: int, postprocess: dict[str, Any]) -> tuple[ParamSpec, ...]:
    """Parameters that change without a restart; defaults from the loaded model."""
    return (
        ParamSpec("steps", int(steps), "recurrent LRCR steps per pair (the model's by default; 0 skips the "
                  "refinement: the LRCR's input volume read out; no effect on a WTA model)", live=True,
                  int_range=(0, 32)),
        ParamSpec("postprocess.subpixel", bool(postprocess["subpixel"]), "parabola sub-pixel read-out",
                  live=True),
        ParamSpec("postprocess.lr_check", bool(postprocess["lr_check"]), "left-right consistency check, "
                  "inconsistent pixels refilled as postprocess.lr_fill says", live=True),
        ParamSpec("postprocess.lr_threshold", float(postprocess["lr_threshold"]), "largest left-right "
                  "difference (working-resolution px) a consistent pixel may have", live=True,
                  float_range=(0.1, 16.0)),
        ParamSpec("postprocess.lr_fill", str(postprocess["lr_fill"]), "how pixels failing the left-right check "
                  "are filled: background (nearest consistent pixel on the background side) or weighted_median "
                  "(then an image-guided weighted median)", live=True, choices=LR_FILLS),
        ParamSpec("postprocess.attention_fill", float(postprocess["attention_fill"]), "with lr_check, also refill "
                  "the pixels whose attention exceeds this (0: off; on at 0.5 in default and fast)", live=True,
                  float_range=(0.0, 0.99)),
        ParamSpec("postprocess.error_refill", float(postprocess["error_refill"]), "after the working-resolution "
                  "LRCR, refill the pixels whose learned error map exceeds this (0: off)", live=True,
                  float_range=(0.0, 0.99)),
        ParamSpec("postprocess.full_res_step", bool(postprocess["full_res_step"]), "full-resolution sub-pixel "
                  "step after upsampling (ZNCC of the input images near the disparity; on in fast)", live=True),
        ParamSpec("postprocess.median", bool(postprocess["median"]), "5x5 median filter", live=True),
        ParamSpec("postprocess.bilateral", bool(postprocess["bilateral"]), "joint bilateral filter guided by the "
                  "image", live=True),
        ParamSpec("postprocess.weighted_median", bool(postprocess["weighted_median"]), "weighted median filter "
                  "guided by the image (after median and bilateral)", live=True),
        ParamSpec("postprocess.weighted_median_edge", float(postprocess["weighted_median_edge"]), "with "
                  "weighted_median, filter only the pixels whose 3x3 disparity range exceeds this (px; 0: every "
                  "pixel; 1 in default and fast)", live=True, float_range=(0.0, 16.0)),
        ParamSpec("points2_attention_threshold", 0.5, "points whose attention is above this are left out of "
                  "points2", live=True, float_range=(0.0, 1.0)),
    )


def descriptor(spec: ParamSpec):
    """rcl_interfaces/ParameterDescriptor of a spec (ranges, read-only unless live)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    d = ParameterDescriptor(name=spec.name, description=spec.description, read_only=not spec.live)
    if spec.int_range is not None:
        d.integer_range = [IntegerRange(from_value=spec.int_range[0], to_value=spec.int_range[1], step=1)]
    if spec.float_range is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.float_range[0]),
                                                     to_value=float(spec.float_range[1]), step=0.0)]
    if spec.choices is not None:
        d.additional_constraints = "one of: " + ", ".join(spec.choices)
    return d


def declare(node, specs: tuple[ParamSpec, ...]) -> dict[str, Any]:
    """Declare ``specs`` on ``node`` (overrides from --params-file / -p apply) and return their values.

    A value of the wrong type or out of range becomes one :class:`InputError` naming the parameter.
    """
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

    values: dict[str, Any] = {}
    for spec in specs:
        try:
            param = node.declare_parameter(spec.name, spec.default, descriptor(spec))
        except InvalidParameterTypeException as exc:
            raise InputError(f"parameter {spec.name!r} must be a {type(spec.default).__name__} "
                             f"(e.g. {spec.default!r}): {exc}") from None
        except InvalidParameterValueException as exc:
            raise InputError(f"parameter {spec.name!r}: {exc}") from None
        value = param.value
        problem = spec.check(value)
        if problem:
            raise InputError(problem)
        values[spec.name] = value
    return values


def parameter_table() -> str:
    """Every parameter as a Markdown table (name, default, range or choices, live, description): the table of
    docs/interfaces.md, which a test keeps equal to this. Live defaults other than fixed ones are the model's."""
    from ..model.postprocess import PostProcessConfig

    rows = ["| parameter | default | range | live | description |", "|---|---|---|---|---|"]
    for spec in (*STATIC_PARAMS, *live_params(0, PostProcessConfig().to_dict())):
        model_default = spec.live and (spec.name == "steps" or spec.name.startswith("postprocess."))
        default = "the model's" if model_default else f"`{json.dumps(spec.default)}`"
        if spec.int_range is not None:
            allowed = f"{spec.int_range[0]}..{spec.int_range[1]}"
        elif spec.float_range is not None:
            allowed = f"{spec.float_range[0]:g}..{spec.float_range[1]:g}"
        elif spec.choices is not None:
            allowed = ", ".join(spec.choices)
        else:
            allowed = ""
        rows.append(f"| `{spec.name}` | {default} | {allowed} | {'yes' if spec.live else ''} | {spec.description} |")
    return "\n".join(rows) + "\n"
