"""Write lrcr_ros/weights/int8_calibration.json: the int8 activation ranges of every shipped preset's MC-CNN
tower under the default calibration (lrcr_ros/model/tower_inference.py), keyed by the tower's weights
fingerprint, so that `precision: int8` (what `auto` picks on AVX2 CPUs) needs no calibration at start-up.
Deterministic: the calibration images are procedural, from a fixed seed.

    .venv/bin/python scripts/int8_calibration.py
"""
from __future__ import annotations

import json

import torch

from lrcr_ros.model.stereo_model import load_stereo_model
from lrcr_ros.model.tower_inference import (CALIBRATION_FILE, CALIBRATION_SEED, activation_ranges,
                                            calibration_images, is_plain_tower, quantize_tower, weights_fingerprint)
from lrcr_ros.presets import preset_names, resolve_model

SHIPPED = ("default", "fast", "mccnn_wta", "mccnn_sgm", "mccnn_accurate_wta", "default_wo_atten", "default_wo_comp",
           "default_nonrecurrent")


def main() -> None:
    torch.set_num_threads(2)
    towers: dict[str, dict] = {}
    images = calibration_images()
    for name in SHIPPED:
        if name not in preset_names():
            raise SystemExit(f"preset {name} is gone: update SHIPPED in {__file__}")
        tower = load_stereo_model(resolve_model(name)).cost_net.features_net
        if not is_plain_tower(tower):
            continue
        key = weights_fingerprint(tower)
        if key in towers:
            towers[key]["presets"].append(name)
            continue
        towers[key] = {"presets": [name], **activation_ranges(quantize_tower(tower, images))}
        print(name, key, towers[key])
    data = {"written_by": "scripts/int8_calibration.py", "calibration_seed": CALIBRATION_SEED,
            "torch": torch.__version__, "towers": towers}
    CALIBRATION_FILE.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {CALIBRATION_FILE}")


if __name__ == "__main__":
    main()
