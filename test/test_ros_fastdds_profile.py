"""lrcr_ros.ros.fastdds_profile: which Fast DDS profile the node and the tools load, and the profile itself."""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from lrcr_ros.errors import InputError
from lrcr_ros.ros.fastdds_profile import (PROFILE_ENV, PROFILES_FILE_VARS, apply_profile, choose_profile,
                                          large_images_profile, lost_sample_hint, profile_in_force)

REPO = Path(__file__).resolve().parents[1]
NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def room() -> int:
    """/dev/shm with 1 GB free."""
    return 1 << 30


def test_auto_picks_the_shipped_profile_and_sets_both_variables(tmp_path):
    env: dict[str, str] = {}
    choice = apply_profile(env, cwd=tmp_path, free_shm=room)
    assert choice.path == (REPO / "config" / "dds" / "fastdds_large_images.xml").resolve()
    assert [env[v] for v in PROFILES_FILE_VARS] == [str(choice.path)] * 2
    assert profile_in_force(env) == str(choice.path) and profile_in_force({}) == "defaults"


@pytest.mark.parametrize("env, why", [
    ({PROFILE_ENV: "off"}, "=off"),
    ({PROFILE_ENV: "OFF", "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"}, "=off"),
    ({"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}, "rmw_cyclonedds_cpp"),
    ({"FASTRTPS_DEFAULT_PROFILES_FILE": "/etc/mine.xml"}, "FASTRTPS_DEFAULT_PROFILES_FILE=/etc/mine.xml"),
    ({"FASTDDS_DEFAULT_PROFILES_FILE": "/etc/mine.xml"}, "FASTDDS_DEFAULT_PROFILES_FILE"),
    ({"FASTDDS_BUILTIN_TRANSPORTS": "LARGE_DATA", PROFILE_ENV: "auto"}, "FASTDDS_BUILTIN_TRANSPORTS=LARGE_DATA"),
])
def test_a_users_own_configuration_is_left_alone(tmp_path, env, why):
    before = dict(env)
    choice = apply_profile(env, cwd=tmp_path, free_shm=room)
    assert choice.path is None and why in choice.reason
    assert env == before


def test_auto_keeps_the_defaults_when_dev_shm_is_nearly_full(tmp_path):
    choice = choose_profile({}, tmp_path, lambda: 20 * 2 ** 20)
    assert choice.path is None and "only 20 MB free in /dev/shm, under the 32 MB" in choice.reason
    assert choose_profile({}, tmp_path, lambda: None).path is not None  # no /dev/shm to measure: load it


def test_a_profiles_file_in_the_working_directory_is_left_alone(tmp_path):
    (tmp_path / "DEFAULT_FASTRTPS_PROFILES.xml").write_text("<profiles/>")
    choice = choose_profile({}, tmp_path)
    assert choice.path is None and "DEFAULT_FASTRTPS_PROFILES.xml" in choice.reason


def test_an_explicit_profile_file_and_a_bad_one(tmp_path):
    mine = tmp_path / "mine.xml"
    mine.write_text("<profiles/>")
    assert choose_profile({PROFILE_ENV: str(mine)}, tmp_path, room).path == mine.resolve()
    assert choose_profile({PROFILE_ENV: str(mine)}, tmp_path, lambda: 0).path == mine.resolve()  # yours: as is
    with pytest.raises(InputError, match=f"{PROFILE_ENV}='nosuch.xml': no such file"):
        choose_profile({PROFILE_ENV: "nosuch.xml"}, tmp_path)


def test_the_profile_replaces_the_builtin_transports_by_a_segment_that_holds_camera_pairs():
    root = ET.parse(large_images_profile()).getroot()
    descriptors = {d.findtext("f:transport_id", namespaces=NS): d
                   for d in root.findall("f:transport_descriptors/f:transport_descriptor", NS)}
    participant = root.find("f:participant", NS)
    assert participant is not None and participant.get("is_default_profile") == "true"
    rtps = participant.find("f:rtps", NS)
    used = [t.text for t in rtps.findall("f:userTransports/f:transport_id", NS)]
    assert rtps.findtext("f:useBuiltinTransports", namespaces=NS) == "false"  # else the 512 KB segment stays
    assert sorted(descriptors[t].findtext("f:type", namespaces=NS) for t in used) == ["SHM", "UDPv4"]
    shm = next(descriptors[t] for t in used if descriptors[t].findtext("f:type", namespaces=NS) == "SHM")
    pair_720p = 2 * 1280 * 720 * 3
    assert int(shm.findtext("f:segment_size", namespaces=NS)) >= 2 * pair_720p


def test_lost_sample_hint_only_for_messages_over_the_default_segment():
    assert lost_sample_hint(512 * 1024, {}) == ""
    hint = lost_sample_hint(640 * 480 * 3, {})
    assert "0.9 MB" in hint and f"FASTRTPS_DEFAULT_PROFILES_FILE={large_images_profile()}" in hint
    assert lost_sample_hint(640 * 480 * 3, {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}) == ""
