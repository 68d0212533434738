"""Bad inputs a user may hand `gr-jax`, each with the phrase its one-line error must contain.

`CASES` drives tests/e2e/test_bad_inputs.py (in-process, `gr_jax.cli.main`); run this file to
try every case as a user would (`.venv/bin/gr-jax` in a subprocess) and write the evidence
table, input / command / exit code / message:

    .venv/bin/python tests/e2e/bad_inputs.py [/work/notes/bad_inputs.md]
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np


@dataclasses.dataclass(frozen=True)
class Inputs:
    """The clean exports (read-only) and a scratch folder for one case."""

    tum: Path
    euroc: Path
    trajectory: Path  # a valid TUM trajectory of the clip
    observations: Path  # a valid observation file of the clip
    work: Path


def _tum_copy(x: Inputs) -> Path:
    dest = x.work / "tum"
    shutil.copytree(x.tum, dest)
    return dest


def _rgb_files(root: Path) -> list[Path]:
    rows = [ln.split() for ln in (root / "rgb.txt").read_text().splitlines()
            if ln and not ln.startswith("#")]
    return [root / r[1] for r in rows]


def _edit_line(path: Path, k: int, edit: Callable[[str], str]) -> None:
    """Apply edit to the k-th data (non-comment) line of a text file."""
    lines = path.read_text().splitlines(keepends=True)
    data = [i for i, ln in enumerate(lines) if ln.strip() and not ln.startswith("#")]
    lines[data[k]] = edit(lines[data[k]])
    path.write_text("".join(lines))


def missing_folder(x):
    return ["run", x.work / "no_such_folder"]


def wrong_layout(x):
    d = x.work / "random"
    d.mkdir()
    (d / "notes.txt").write_text("hello\n")
    (d / "blob.bin").write_bytes(bytes(range(256)))
    return ["run", d]


def corrupt_png(x):
    root = _tum_copy(x)
    _rgb_files(root)[3].write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(200))  # frame 3 of 16
    return ["refine", root]


def empty_rgb_txt(x):
    root = _tum_copy(x)
    (root / "rgb.txt").write_text("# color images\n# timestamp filename\n")
    return ["run", root]


def repeated_stamp(x):
    root = _tum_copy(x)
    rows = [ln for ln in (root / "rgb.txt").read_text().splitlines() if not ln.startswith("#")]
    t5 = rows[5].split()[0]
    _edit_line(root / "rgb.txt", 6, lambda ln: f"{t5} {ln.split()[1]}\n")
    return ["run", root]


def nan_gt_pose(x):
    root = _tum_copy(x)
    _edit_line(root / "groundtruth.txt", 4, lambda ln: " ".join(
        ln.split()[:2] + ["nan"] + ln.split()[3:]) + "\n")
    return ["run", root]


def nan_trajectory_pose(x):
    traj = x.work / "trajectory.txt"
    shutil.copy(x.trajectory, traj)
    _edit_line(traj, 2, lambda ln: " ".join(ln.split()[:4] + ["nan"] * 4) + "\n")
    return ["refine", x.tum, "--trajectory", traj, "--observations", x.observations]


def calibration_too_few(x):
    root = _tum_copy(x)
    (root / "calibration.txt").write_text("102.4 102.4 64.78\n")
    return ["run", root]


def calibration_non_numeric(x):
    root = _tum_copy(x)
    (root / "calibration.txt").write_text("fx=102.4 fy=102.4 cx=64.78 cy=46.54\n")
    return ["run", root]


def unknown_key(x):
    return ["run", x.tum, "--set", "refine.learning_rate=1e-4"]


def float_for_int(x):
    return ["run", x.tum, "--set", "refine.keyframe_steps=2.7"]


def text_for_float(x):
    return ["refine", x.tum, "--set", "refine.lr=abc"]


def unknown_loss(x):
    return ["run", x.tum, "--set", "losses.weights={foo: 1}"]


def value_for_section(x):
    return ["run", x.tum, "--set", "tsdf=1"]


def start_past_end(x):
    return ["run", x.tum, "--start", "16", "--frames", "4"]


def images_on_one_stamp(x):
    d = x.work / "plain"
    d.mkdir()
    for f in _rgb_files(x.tum)[:4]:
        shutil.copy(f, d / f.name)
    shutil.copy(_rgb_files(x.tum)[0], d / (_rgb_files(x.tum)[0].stem + "0.png"))
    return ["run", d]


def points_without_trajectory(x):
    pts = x.work / "points.npy"
    np.save(pts, np.zeros((10, 3)))
    return ["run", x.tum, "--points", pts]


def out_is_a_file(x):
    f = x.work / "out_file"
    f.write_text("not a folder\n")
    return ["refine", x.tum, "--out", f]


def other_clock(x):
    traj = x.work / "trajectory.txt"
    lines = x.trajectory.read_text().splitlines()
    traj.write_text("".join(ln + "\n" if ln.startswith("#") else
                            f"{float(ln.split()[0]) + 1.7e9:.6f} {' '.join(ln.split()[1:])}\n"
                            for ln in lines))
    return ["refine", x.tum, "--trajectory", traj, "--observations", x.observations]


def observations_bad_line(x):
    obs = x.work / "observations.txt"
    shutil.copy(x.observations, obs)
    _edit_line(obs, 10, lambda ln: ln.rsplit(" ", 1)[0] + "\n")  # depth missing
    return ["refine", x.tum, "--trajectory", x.trajectory, "--observations", obs]


def wrong_size_mid_sequence(x):
    import cv2

    root = _tum_copy(x)
    f = _rgb_files(root)[2]
    cv2.imwrite(str(f), cv2.resize(cv2.imread(str(f)), (64, 48)))
    return ["refine", root]


def truncated_groundtruth(x):
    root = _tum_copy(x)
    gt = root / "groundtruth.txt"
    text = gt.read_text()
    gt.write_text(text[: len(text) * 2 // 3])  # cut inside a line, as an interrupted copy does
    return ["run", root]


def euroc_without_sensor_yaml(x):
    root = x.work / "euroc"
    shutil.copytree(x.euroc, root)
    (root / "mav0" / "cam0" / "sensor.yaml").unlink()
    return ["run", root]


def unknown_model(x):
    return ["run", x.tum, "--set", "model=nope"]


def unknown_freeze_group(x):
    return ["refine", x.tum, "--set", "refine.freeze=[nope]"]


def no_loss_terms(x):
    return ["refine", x.tum, "--set", "losses.weights={}"]


def slam_and_trajectory(x):
    return ["run", x.tum, "--slam", "--trajectory", x.trajectory]


def missing_trajectory_file(x):
    return ["refine", x.tum, "--trajectory", x.work / "no_such_traj.txt"]


def points_wrong_shape(x):
    pts = x.work / "points.npy"
    np.save(pts, np.zeros((10, 2)))
    return ["refine", x.tum, "--trajectory", x.trajectory, "--points", pts]


def missing_config(x):
    return ["run", x.tum, "--config", x.work / "no_such.yaml"]


def depth_txt_lists_missing_file(x):
    root = _tum_copy(x)
    _rgb = sorted((root / "depth").iterdir())
    _rgb[7].unlink()
    return ["run", root]


def _euroc_copy(x: Inputs) -> Path:
    dest = x.work / "euroc"
    shutil.copytree(x.euroc, dest)
    return dest


def euroc_garbage_csv_line(x):
    root = _euroc_copy(x)
    with open(root / "mav0" / "cam0" / "data.csv", "a") as fh:
        fh.write("garbage,,,\n")
    return ["refine", root]


def euroc_invalid_yaml(x):
    root = _euroc_copy(x)
    (root / "mav0" / "cam0" / "sensor.yaml").write_text("intrinsics: [1, 2\n")
    return ["refine", root]


def euroc_nan_gt_pose(x):
    root = _euroc_copy(x)
    path = root / "mav0" / "state_groundtruth_estimate0" / "data.csv"
    _edit_line(path, 3, lambda ln: ",".join([ln.split(",")[0], "nan", *ln.split(",")[2:]]))
    return ["refine", root]


def points_not_npy(x):
    pts = x.work / "points.npy"
    pts.write_bytes(b"not an array")
    return ["refine", x.tum, "--trajectory", x.trajectory, "--points", pts]


def eval_range_inverted(x):
    return ["refine", x.tum, "--set", "eval.min_depth=20"]


def unknown_synthetic(x):
    return ["run", "synthetic:val/nope"]


@dataclasses.dataclass(frozen=True)
class Case:
    name: str
    input: str  # what is wrong, in a user's words
    build: Callable[[Inputs], list]  # -> argv without --out
    phrase: str  # the message must contain it (case-insensitive)
    mid_run: bool = False  # fails after refinement started (the run's output folder exists)


CASES = [
    Case("missing_folder", "sequence folder does not exist", missing_folder, "no such folder"),
    Case("wrong_layout", "folder of random files (no rgb.txt / mav0 / color+pose)",
         wrong_layout, "is not a TUM"),
    Case("corrupt_png", "rgb PNG of frame 3 is garbage bytes", corrupt_png,
         "cannot read image", mid_run=True),
    Case("empty_rgb_txt", "rgb.txt holds only comments", empty_rgb_txt, "lists no images"),
    Case("repeated_stamp", "rgb.txt lists two images at one timestamp", repeated_stamp,
         "repeats timestamp"),
    Case("nan_gt_pose", "groundtruth.txt line with tx = nan", nan_gt_pose, "invalid pose"),
    Case("nan_trajectory_pose", "--trajectory line with a NaN quaternion", nan_trajectory_pose,
         "invalid pose"),
    Case("calibration_too_few", "calibration.txt with 3 numbers", calibration_too_few,
         "calibration.txt"),
    Case("calibration_non_numeric", "calibration.txt with fx=... words", calibration_non_numeric,
         "calibration.txt"),
    Case("unknown_key", "--set refine.learning_rate=1e-4 (no such field)", unknown_key,
         "keyframe_translation"),
    Case("float_for_int", "--set refine.keyframe_steps=2.7", float_for_int, "integer"),
    Case("text_for_float", "--set refine.lr=abc", text_for_float, "refine.lr"),
    Case("unknown_loss", "--set losses.weights={foo: 1}", unknown_loss, "photometric"),
    Case("value_for_section", "--set tsdf=1", value_for_section, "tsdf is a section"),
    Case("start_past_end", "--start 16 on a 16-frame folder", start_past_end,
         "past the end of its 16 frames"),
    Case("images_on_one_stamp", "folder of images named 1.5.png and 1.50.png (one stamp)",
         images_on_one_stamp, "are one timestamp"),
    Case("points_without_trajectory", "--points without --trajectory",
         points_without_trajectory, "add --trajectory"),
    Case("out_is_a_file", "--out names an existing file", out_is_a_file, "not a folder"),
    Case("other_clock", "--trajectory stamps 1.7e9 s later (another clock)", other_clock,
         "same clock"),
    Case("observations_bad_line", "--observations line with 3 numbers", observations_bad_line,
         "line "),
    Case("wrong_size_mid_sequence", "rgb PNG of frame 2 is 64x48, the others 128x96",
         wrong_size_mid_sequence, "64x48", mid_run=True),
    Case("truncated_groundtruth", "groundtruth.txt cut off in the middle of a line",
         truncated_groundtruth, "groundtruth.txt line"),
    Case("euroc_without_sensor_yaml", "EuRoC folder without cam0/sensor.yaml",
         euroc_without_sensor_yaml, "sensor.yaml"),
    Case("unknown_model", "--set model=nope", unknown_model, "shipped models"),
    Case("unknown_freeze_group", "--set refine.freeze=[nope]", unknown_freeze_group,
         "refine.freeze"),
    Case("no_loss_terms", "--set losses.weights={}", no_loss_terms, "no loss term"),
    Case("slam_and_trajectory", "--slam with --trajectory (two sources of poses)",
         slam_and_trajectory, "--slam and --trajectory"),
    Case("missing_trajectory_file", "--trajectory names a missing file",
         missing_trajectory_file, "no such file"),
    Case("points_wrong_shape", "--points .npy of shape [10, 2]", points_wrong_shape,
         "[M, 3]"),
    Case("missing_config", "--config names a missing file", missing_config, "no_such.yaml"),
    Case("depth_txt_lists_missing_file", "depth.txt lists a PNG that is not there",
         depth_txt_lists_missing_file, "listed in depth.txt"),
    Case("unknown_synthetic", "synthetic:val/nope (no such sequence)", unknown_synthetic,
         "no such synthetic sequence (val has ['mav', 'handheld'"),
    Case("unknown_split", "synthetic:nosplit/x", lambda x: ["refine", "synthetic:nosplit/x"],
         "splits are train, val, test"),
    Case("euroc_garbage_csv_line", "EuRoC cam0/data.csv with a line 'garbage,,,'",
         euroc_garbage_csv_line, "cam0/data.csv line"),
    Case("euroc_invalid_yaml", "EuRoC cam0/sensor.yaml that is not YAML", euroc_invalid_yaml,
         "not valid YAML (line 1"),
    Case("euroc_nan_gt_pose", "EuRoC ground-truth csv line with p_x = nan", euroc_nan_gt_pose,
         "invalid pose at ns"),
    Case("points_not_npy", "--points file that is not a .npy", points_not_npy,
         "not a .npy array"),
    Case("eval_range_inverted", "--set eval.min_depth=20 (above max_depth 10)",
         eval_range_inverted, "min_depth < max_depth"),
]


def non_monotonic_stamps(x):
    root = _tum_copy(x)
    lines = (root / "rgb.txt").read_text().splitlines(keepends=True)
    head = [ln for ln in lines if ln.startswith("#")]
    data = [ln for ln in lines if not ln.startswith("#")]
    data[4], data[9] = data[9], data[4]
    (root / "rgb.txt").write_text("".join(head + data))
    return ["refine", root]


# Unusual inputs that are not errors, by design (the table says why).
ACCEPTED = [
    (Case("non_monotonic_stamps", "rgb.txt lines out of time order", non_monotonic_stamps, ""),
     "sorted by timestamp, as TUM's associate.py does (tests/data/test_tum.py)"),
]


def argv_with_out(case: Case, x: Inputs) -> list[str]:
    argv = [str(a) for a in case.build(x)]
    return argv if "--out" in argv else [*argv, "--out", str(x.work / "out")]


def _table(rows: list[tuple[str, str, int, str]]) -> str:
    def cell(s: str) -> str:
        return s.replace("|", "\\|")

    lines = ["| input | command | exit code | message (stderr) |", "| --- | --- | --- | --- |"]
    lines += [f"| {cell(i)} | `{cell(c)}` | {code} | {cell(msg)} |" for i, c, code, msg in rows]
    return "\n".join(lines) + "\n"


def _main(dest: Path) -> None:
    import tempfile

    from e2e_inputs import make_estimate

    from gr_jax.data.euroc import write_euroc
    from gr_jax.data.synthetic import load_sequence
    from gr_jax.data.tum import write_tum

    exe = Path(sys.executable).with_name("gr-jax")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        clip = load_sequence("val", "mav", width=128, height=96, num_frames=16)
        tum, euroc = write_tum(clip, tmp / "tum"), write_euroc(clip, tmp / "euroc",
                                                               n_points=300_000)
        est = make_estimate(clip, tmp / "est", 1.0)
        rows, accepted = [], []
        for case in [*CASES, *(c for c, _ in ACCEPTED)]:
            work = tmp / case.name
            work.mkdir()
            x = Inputs(tum, euroc, est.trajectory, est.observations, work)
            argv = argv_with_out(case, x)
            p = subprocess.run([str(exe), *argv], capture_output=True, text=True)
            # Progress bars share stderr; the message is the last line.
            lines = [ln for ln in p.stderr.replace("\r", "\n").splitlines() if ln.strip()]
            msg = lines[-1] if lines else ""
            shown = " ".join(["gr-jax", *argv]).replace(str(tmp), "$TMP")
            msg = msg.replace(str(tmp), "$TMP")
            why = dict((c.name, w) for c, w in ACCEPTED).get(case.name)
            if why is None:
                rows.append((case.input, shown, p.returncode, msg))
            else:
                accepted.append((case.input, shown, p.returncode, why))
            print(p.returncode, msg, file=sys.stderr)
    dest.write_text("# Bad inputs tried through `gr-jax` (issue 10 evidence)\n\n"
                    "Generated by `.venv/bin/python tests/e2e/bad_inputs.py` on a 16-frame "
                    "128x96 export of synthetic val/mav; each input runs as a subprocess, "
                    "the message is the last stderr line ($TMP = the scratch folder).\n\n"
                    + _table(rows) + "\nAccepted by design (exit code, and why):\n\n"
                    + _table(accepted).replace("message (stderr)", "why"))


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).parent))
    _main(Path(sys.argv[1] if len(sys.argv) > 1 else "/work/notes/bad_inputs.md"))
