"""experiments/slam_diagnose.py's bookkeeping: sequence names with tags, the summary, compare."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

_PATH = Path(__file__).resolve().parents[2] / "experiments" / "slam_diagnose.py"
_spec = importlib.util.spec_from_file_location("slam_diagnose", _PATH)
sd = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(sd)


def test_parse_name_tags_override_defaults():
    assert sd.parse_name("val/mav") == ("val", "mav", None, 0.0, None, None)
    assert sd.parse_name("train/room_038:300@exp0.012@furnished") == \
        ("train", "room_038", 300, 0.012, "furnished", None)
    assert sd.parse_name("train/room_005:400", 0.01, "open") == \
        ("train", "room_005", 400, 0.01, "open", None)
    assert sd.parse_name("train/room_002:400@mav20")[5] == 20.0
    assert sd.parse_name("train/room_005@lowtex", 0.0, "open")[4] == "lowtex"
    with pytest.raises(ValueError, match="unknown tag"):
        sd.parse_name("train/room_005@bogus")
    for bad in ("exp", "mav"):
        with pytest.raises(ValueError, match="unknown tag"):
            sd.parse_name(f"train/room_005@{bad}")
    with pytest.raises(ValueError, match="train rooms only"):
        sd.parse_name("val/mav@exp0.012")
    for bad in ("mav", "train/room_000:x"):
        with pytest.raises(ValueError, match="expected split/name"):
            sd.parse_name(bad)
    with pytest.raises(ValueError, match="no sequence"):
        sd.parse_name("train/room_999")
    for name in sd.PANEL:  # every panel entry parses, and only train rooms carry variants
        split, _, _, exposure, style, mav = sd.parse_name(name)
        assert split in ("train", "val") and \
            (split == "train" or not (exposure or style or mav is not None))


def test_summary_and_compare(tmp_path):
    a = [{"sequence": "s1", "tracked": 1.0, "ate_rmse": 0.1},
         {"sequence": "s2", "tracked": 0.9, "ate_rmse": 2.0, "ate_largest_map": 0.4}]
    b = [{"sequence": "s1", "tracked": 1.0, "ate_rmse": 0.2},
         {"sequence": "s3", "tracked": 1.0, "ate_rmse": 0.3}]
    s = sd.summary(a)["summary"]
    assert s["min_tracked"] == 0.9 and s["with_ate"] == 2
    np.testing.assert_allclose(s["geomean_ate"], np.sqrt(0.1 * 0.4), atol=1e-4)  # largest map
    pa, pb = tmp_path / "a.jsonl", tmp_path / "b.jsonl"
    pa.write_text("\n".join(json.dumps(r) for r in a + [sd.summary(a)]) + "\n")
    pb.write_text("\n".join(json.dumps(r) for r in b) + "\n")
    table = sd.compare([str(pa), str(pb)]).splitlines()
    assert table[2] == "| s1 | 0.100 / 1.00 | 0.200 / 1.00 |"
    assert table[3] == "| s2 | 0.400 / 0.90 |  |"
    assert table[-1].startswith("| geometric mean ATE (1 shared) | 0.1000 | 0.2000")


def test_scale_jumps_finds_a_step_once_and_ignores_drift_and_map_changes():
    local = np.r_[np.full(50, 0.22), np.full(50, 0.15)]
    maps = np.zeros(100, int)
    assert sd.scale_jumps(local, maps) == [
        dict(frame=50, last_before=49, map=0, before=0.22, after=0.15)]
    holes = local.copy()
    holes[::3] = np.nan  # frames with too few points are skipped
    assert [(j["frame"], j["last_before"]) for j in sd.scale_jumps(holes, maps)] == [(50, 49)]
    drift = 0.2 * np.exp(np.linspace(0.0, 0.5, 100))  # 65 % over the run, 5 % per window
    assert sd.scale_jumps(drift, maps) == []
    two = maps.copy()
    two[50:] = 1  # a new map has a scale of its own: no jump
    assert sd.scale_jumps(local, two) == []
    small = np.r_[np.full(50, 0.22), np.full(50, 0.20)]  # 10 %: under the 1.2 factor
    assert sd.scale_jumps(small, maps) == []


def test_scale_jumps_across_unmeasured_and_lost_stretches_and_per_map():
    # all points new (no measured frame) or no pose at all: the jump spans the stretch
    for fill in ("nan", "lost"):
        local = np.r_[np.full(50, 0.3), np.full(12, np.nan), np.full(50, 0.17)]
        maps = np.zeros(len(local), int)
        if fill == "lost":
            maps[50:62] = -1
        assert sd.scale_jumps(local, maps) == [
            dict(frame=62, last_before=49, map=0, before=0.3, after=0.17)]
    # one map steps down at 40, another at 60: two jumps, not one merged across the maps
    local = np.r_[np.full(40, 0.3), np.full(10, 0.2), np.full(10, 0.5), np.full(40, 0.33)]
    maps = np.r_[np.zeros(50, int), np.ones(50, int)]
    got = sd.scale_jumps(local, maps, window=4)
    assert [(j["map"], j["frame"], j["before"], j["after"]) for j in got] == [
        (0, 40, 0.3, 0.2), (1, 60, 0.5, 0.33)]


def test_scale_jumps_merge_a_broken_run_but_not_an_opposite_step():
    # two steps down (1.25x, 1.26x) 6 frames apart, their runs of steps broken between them:
    # one event, from the first scale to the last; 20 frames apart: two
    for gap, want in ((6, [(0.3, 0.19)]), (20, [(0.3, 0.24), (0.24, 0.19)])):
        local = np.r_[np.full(40, 0.3), np.full(gap, 0.24), np.full(40, 0.19)]
        got = sd.scale_jumps(local, np.zeros(len(local), int), window=4)
        assert [(j["before"], j["after"]) for j in got] == want, gap
    # down and straight back up within a window: two jumps, opposite in direction
    local = np.r_[np.full(40, 0.3), np.full(6, 0.15), np.full(40, 0.3)]
    got = sd.scale_jumps(local, np.zeros(len(local), int), window=4)
    assert [(j["before"], j["after"]) for j in got] == [(0.3, 0.15), (0.15, 0.3)]
