"""Dataset readers on tiny fixtures written in each set's exact on-disk layout and formats."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from lrcr_ros.data.datasets import (KITTI2015, Middlebury2014, Motorcycle, SceneFlow, open_dataset,
                                    read_middlebury_calib)
from lrcr_ros.data.formats import write_kitti_disparity, write_pfm, write_rgb_png
from lrcr_ros.data.resize import ground_truth_at
from lrcr_ros.data.synthetic import SyntheticStereo
from lrcr_ros.errors import InputError

H, W = 12, 20


def rgb(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (H, W, 3), dtype=np.uint8)


def disparity(seed: int, high: float = 40.0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0.5, high, (H, W)).astype(np.float32)


def write_gray_png(path: Path, values: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), values.astype(np.uint8))


def put_rgb(path: Path, image: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_rgb_png(path, image)


def put_pfm(path: Path, values: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_pfm(path, values)


# ----------------------------------------------------------------------------------------------------------- KITTI
def make_kitti(root: Path) -> dict:
    truth = {}
    for i in range(2):
        frame = f"{i:06d}_10.png"
        left, right = rgb(10 * i), rgb(10 * i + 1)
        d = np.round(disparity(i) * 256) / 256
        d[0, :5] = 0  # unknown
        noc = d.copy()
        noc[5:, 10:] = 0  # occluded pixels are missing from disp_noc_0
        for name, image in (("image_2", left), ("image_3", right)):
            put_rgb(root / "training" / name / frame, image)
            put_rgb(root / "training" / name / f"{i:06d}_11.png", rgb(99))  # the second frame, not a stereo pair
        for name, values in (("disp_occ_0", d), ("disp_noc_0", noc)):
            (root / "training" / name).mkdir(parents=True, exist_ok=True)
            write_kitti_disparity(root / "training" / name / frame, values)
        put_rgb(root / "testing" / "image_2" / frame, left)
        put_rgb(root / "testing" / "image_3" / frame, right)
        truth[i] = (left, right, d, noc)
    calib = root / "training" / "calib_cam_to_cam" / "000000.txt"
    calib.parent.mkdir(parents=True)
    calib.write_text("calib_time: 09-Jan-2012 13:57:47\n"
                     "P_rect_02: 7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 7.215377e+02 "
                     "1.728540e+02 2.163791e-01 0.000000e+00 0.000000e+00 1.000000e+00 2.745884e-03\n"
                     "P_rect_03: 7.215377e+02 0.000000e+00 6.095593e+02 -3.395242e+02 0.000000e+00 7.215377e+02 "
                     "1.728540e+02 2.199936e+00 0.000000e+00 0.000000e+00 1.000000e+00 2.729905e-03\n")
    return truth


def test_kitti2015_reads_images_disparity_and_both_masks(tmp_path):
    truth = make_kitti(tmp_path)
    ds = KITTI2015(tmp_path)
    assert len(ds) == 2
    for i in range(2):
        s = ds[i]
        left, right, d, noc = truth[i]
        np.testing.assert_array_equal(s.left, left)
        np.testing.assert_array_equal(s.right, right)
        np.testing.assert_array_equal(s.valid, d > 0)
        np.testing.assert_allclose(s.disparity, d, atol=1e-6)
        np.testing.assert_array_equal(s.valid_noc, noc > 0)
        assert s.valid_noc.sum() < s.valid.sum() and not (s.valid_noc & ~s.valid).any()
        assert s.disparity_right is None and s.name == f"kitti2015/training/{i:06d}_10"
    calib = ds[0].calibration
    assert calib["fx"] == pytest.approx(721.5377) and calib["cx"] == pytest.approx(609.5593)
    assert calib["baseline"] == pytest.approx((44.85728 + 339.5242) / 721.5377)  # about 0.53 m
    assert ds[1].calibration is None
    test = KITTI2015(tmp_path, split="testing")
    assert len(test) == 2 and test[0].disparity is None and test[0].valid is None
    assert len(KITTI2015(tmp_path / "training")) == 2  # the split folder itself works too


def test_kitti2015_names_what_is_missing(tmp_path):
    make_kitti(tmp_path)
    with pytest.raises(InputError, match="nowhere"):
        KITTI2015(tmp_path / "nowhere")
    (tmp_path / "training" / "image_3" / "000001_10.png").unlink()
    with pytest.raises(InputError, match="000001_10.png"):
        KITTI2015(tmp_path)[1]
    (tmp_path / "training" / "disp_occ_0" / "000000_10.png").unlink()
    with pytest.raises(InputError, match="disp_occ_0"):
        KITTI2015(tmp_path)[0]
    for f in (tmp_path / "testing" / "image_3").iterdir():
        f.unlink()
    (tmp_path / "testing" / "image_3").rmdir()
    with pytest.raises(InputError, match="image_3"):
        KITTI2015(tmp_path, split="testing")
    with pytest.raises(InputError, match="split"):
        KITTI2015(tmp_path, split="val")


# ------------------------------------------------------------------------------------------------------ Scene Flow
SCENE_FLOW_FRAMES = {
    "FlyingThings3D": ["TRAIN/A/0000/{view}/0006", "TRAIN/A/0000/{view}/0007", "TRAIN/B/0003/{view}/0010",
                       "TEST/C/0149/{view}/0015"],
    "Monkaa": ["a_rain_of_stones_x2/{view}/0000", "eating_naked_camera_2_x2/{view}/0001"],
    "Driving": ["15mm_focallength/scene_forwards/fast/{view}/0001", "35mm_focallength/scene_backwards/slow/{view}/0002"],
}


def make_scene_flow(root: Path, pass_name: str = "frames_cleanpass") -> dict:
    truth = {}
    seed = 0
    for set_name, frames in SCENE_FLOW_FRAMES.items():
        for frame in frames:
            seed += 1
            left, right = rgb(seed), rgb(seed + 100)
            dl, dr = disparity(seed), disparity(seed + 100)
            dl[2, 3] = np.inf  # not a real Scene Flow value, but an unknown must never count as valid
            for view, image, d in (("left", left, dl), ("right", right, dr)):
                put_rgb(root / set_name / pass_name / (frame.format(view=view) + ".png"), image)
                put_pfm(root / set_name / "disparity" / (frame.format(view=view) + ".pfm"), d)
            truth[f"sceneflow/{set_name}/{frame.format(view='left')}"] = (left, right, dl, dr)
    return truth


def test_scene_flow_walks_every_set_and_reads_both_disparities(tmp_path):
    truth = make_scene_flow(tmp_path)
    ds = SceneFlow(tmp_path)
    assert len(ds) == 8
    assert sorted(ds[i].name for i in range(len(ds))) == sorted(truth)
    for i in range(len(ds)):
        s = ds[i]
        left, right, dl, dr = truth[s.name]
        np.testing.assert_array_equal(s.left, left)
        np.testing.assert_array_equal(s.right, right)
        np.testing.assert_array_equal(s.disparity[s.valid], dl[s.valid])
        assert not s.valid[2, 3] and s.disparity[2, 3] == 0 and s.valid.sum() == H * W - 1
        np.testing.assert_array_equal(s.disparity_right, dr)
        assert s.valid_right.all()


def test_scene_flow_subsets_and_single_set_roots(tmp_path):
    make_scene_flow(tmp_path)
    assert len(SceneFlow(tmp_path, subset="FlyingThings3D/TRAIN")) == 3
    assert len(SceneFlow(tmp_path / "FlyingThings3D", subset="TEST")) == 1
    assert len(SceneFlow(tmp_path / "Monkaa")) == 2
    assert len(SceneFlow(tmp_path / "Driving", subset="15mm_focallength")) == 1
    with pytest.raises(InputError, match="frames_finalpass"):
        SceneFlow(tmp_path, pass_name="frames_finalpass")
    with pytest.raises(InputError, match="VAL"):
        SceneFlow(tmp_path / "FlyingThings3D", subset="VAL")


def test_scene_flow_names_what_is_missing(tmp_path):
    make_scene_flow(tmp_path)
    missing = tmp_path / "Monkaa" / "disparity" / "a_rain_of_stones_x2" / "left" / "0000.pfm"
    missing.unlink()
    ds = SceneFlow(tmp_path / "Monkaa")
    with pytest.raises(InputError, match="0000.pfm"):
        ds[0]
    right = tmp_path / "Driving" / "frames_cleanpass" / "15mm_focallength" / "scene_forwards" / "fast" / "right"
    (right / "0001.png").unlink()
    with pytest.raises(InputError, match="right"):
        SceneFlow(tmp_path / "Driving", subset="15mm_focallength")[0]
    flying = tmp_path / "FlyingThings3D"
    (flying / "disparity").rename(flying / "disparity_elsewhere")
    with pytest.raises(InputError, match="disparity"):
        SceneFlow(flying)


# ------------------------------------------------------------------------------------------------- Middlebury 2014
CALIB = """cam0=[3979.911 0 1244.772; 0 3979.911 1019.507; 0 0 1]
cam1=[3979.911 0 1369.115; 0 3979.911 1019.507; 0 0 1]
doffs=124.343
baseline=193.001
width=2964
height=1988
ndisp=270
isint=0
vmin=23
vmax=245
dyavg=0
dymax=0
"""


def make_middlebury_scene(folder: Path, seed: int, ground_truth: bool = True) -> tuple:
    left, right = rgb(seed), rgb(seed + 1)
    put_rgb(folder / "im0.png", left)
    put_rgb(folder / "im1.png", right)
    (folder / "calib.txt").write_text(CALIB)
    if not ground_truth:
        return left, right, None, None, None
    d0, d1 = disparity(seed, 200), disparity(seed + 1, 200)
    d0[:3, :4] = np.inf
    d1[-2:, -3:] = np.inf
    mask = np.full((H, W), 255, np.uint8)
    mask[5:8, 5:9] = 128  # occluded
    mask[:3, :4] = 0  # no ground truth
    put_pfm(folder / "disp0GT.pfm", d0)
    put_pfm(folder / "disp1GT.pfm", d1)
    write_gray_png(folder / "mask0nocc.png", mask)
    return left, right, d0, d1, mask


def test_middlebury2014_reads_disparities_masks_and_calibration(tmp_path):
    truth = {name: make_middlebury_scene(tmp_path / name, seed) for seed, name in
             enumerate(["Adirondack-perfect", "Motorcycle-imperfect"])}
    ds = Middlebury2014(tmp_path)
    assert len(ds) == 2
    for i, name in enumerate(sorted(truth)):
        s = ds[i]
        left, right, d0, d1, mask = truth[name]
        assert s.name == f"middlebury2014/{name}"
        np.testing.assert_array_equal(s.left, left)
        np.testing.assert_array_equal(s.right, right)
        np.testing.assert_array_equal(s.valid, np.isfinite(d0))
        np.testing.assert_array_equal(s.disparity[s.valid], d0[s.valid])
        assert (s.disparity[~s.valid] == 0).all()
        np.testing.assert_array_equal(s.valid_noc, (mask == 255) & np.isfinite(d0))
        np.testing.assert_array_equal(s.valid_right, np.isfinite(d1))
        np.testing.assert_array_equal(s.disparity_right[s.valid_right], d1[s.valid_right])
        assert s.max_disparity == 270
        assert s.calibration == pytest.approx({"fx": 3979.911, "cx": 1244.772, "cy": 1019.507,
                                               "baseline": 0.193001, "doffs": 124.343})
    one = Middlebury2014(tmp_path / "Adirondack-perfect")  # a single scene folder
    assert len(one) == 1 and one[0].name == "middlebury2014/Adirondack-perfect"


def test_middlebury2014_test_scenes_and_missing_files(tmp_path):
    make_middlebury_scene(tmp_path / "Australia", 5, ground_truth=False)
    s = Middlebury2014(tmp_path)[0]
    assert s.disparity is None and s.valid is None and s.max_disparity == 270
    (tmp_path / "Australia" / "im1.png").unlink()
    with pytest.raises(InputError, match="im1.png"):
        Middlebury2014(tmp_path)[0]
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="im0.png"):
        Middlebury2014(tmp_path / "empty")
    bad = tmp_path / "calib_bad.txt"
    bad.write_text("ndisp=64\n")
    with pytest.raises(InputError, match="calib"):
        read_middlebury_calib(bad)
    with pytest.raises(InputError, match="calib.txt"):
        read_middlebury_calib(tmp_path / "none" / "calib.txt")


# ------------------------------------------------------------------------------------------ Motorcycle and factory
def test_motorcycle_is_one_pair_with_unknowns_masked():
    ds = Motorcycle()
    assert len(ds) == 1
    s = ds[0]
    assert s.left.shape == s.right.shape == (500, 741, 3) and s.left.dtype == np.uint8
    assert 0.85 < s.valid.mean() < 0.99  # about 7 % of the pixels have no ground truth
    assert np.isfinite(s.disparity).all() and (s.disparity[~s.valid] == 0).all()
    assert s.disparity[s.valid].min() > 0 and s.disparity[s.valid].max() <= s.max_disparity
    assert s.calibration["fx"] == pytest.approx(994.978)
    with pytest.raises(IndexError):
        ds[1]


def test_open_dataset_by_kind(tmp_path):
    make_kitti(tmp_path / "kitti")
    make_scene_flow(tmp_path / "sf")
    make_middlebury_scene(tmp_path / "mb" / "Piano-perfect", 3)
    assert isinstance(open_dataset("kitti2015", tmp_path / "kitti"), KITTI2015)
    assert len(open_dataset("KITTI2015", tmp_path / "kitti", split="testing")) == 2
    assert len(open_dataset("sceneflow", tmp_path / "sf", subset="Monkaa")) == 2
    assert len(open_dataset("middlebury2014", tmp_path / "mb")) == 1
    assert isinstance(open_dataset("motorcycle", None), Motorcycle)
    synthetic = open_dataset("synthetic", None, n=3, seed=2, height=32, width=48, max_disparity=8)
    assert isinstance(synthetic, SyntheticStereo) and len(synthetic) == 3 and synthetic[0].left.shape == (32, 48, 3)
    with pytest.raises(InputError, match="unknown dataset kind"):
        open_dataset("kitti2012", tmp_path)
    with pytest.raises(InputError, match="root"):
        open_dataset("middlebury2014", None)
    with pytest.raises(InputError, match="option"):
        open_dataset("kitti2015", tmp_path / "kitti", spilt="training")


def test_ground_truth_at_resizes_by_nearest_neighbour_and_scales_the_values() -> None:
    disp = np.array([[10.0, 20.0, 30.0, 40.0], [50.0, 60.0, 70.0, 80.0]], np.float32)
    valid = np.array([[True, False, True, True], [True, True, True, False]])
    d, v = ground_truth_at(disp, valid, (1, 2), 0.5)  # every other pixel, values halved: no blending
    np.testing.assert_array_equal(d, [[5.0, 15.0]])
    np.testing.assert_array_equal(v, [[True, True]])
    d, v = ground_truth_at(disp, valid, (4, 8), 2.0, offset=1.5)  # each pixel doubled both ways
    assert d.shape == v.shape == (4, 8) and d.dtype == np.float32
    np.testing.assert_array_equal(d[::2, ::2], disp * 2.0 - 1.5)
    np.testing.assert_array_equal(v[1::2, 1::2], valid)
    same, same_valid = ground_truth_at(disp, valid.astype(np.uint8), (2, 4), 1.0)
    np.testing.assert_array_equal(same, disp)
    assert same_valid.dtype == bool and same_valid.tolist() == valid.tolist()
