"""Plain image folders (gr_jax.data.images) and the frame range of `open_sequence`."""

import warnings

import cv2
import numpy as np
import pytest

from gr_jax.data import open_sequence
from gr_jax.data.images import ImageFolderSequence, natural_key, read_images
from gr_jax.data.tum import TUMSequence, write_tum
from gr_jax.geometry.camera import Intrinsics


def image_folder(root, names, size=(8, 6), calibration="100 101 3.5 2.5\n"):
    """Tiny images named `names`, frame k filled with grey level 10 * k (in `names` order)."""
    W, H = size
    root.mkdir(parents=True, exist_ok=True)
    for k, name in enumerate(names):
        assert cv2.imwrite(str(root / name), np.full((H, W, 3), 10 * k, np.uint8))
    if calibration is not None:
        (root / "calibration.txt").write_text(calibration)
    return root


def grey(frame) -> int:
    return int(round(frame.rgb[0, 0, 0] * 255 / 10))


def test_natural_order_puts_frame2_before_frame10(tmp_path):
    names = ["frame10.png", "frame2.png", "Frame1.jpg", "frame100.PNG", "frame9.bmp"]
    assert sorted(names, key=natural_key) == ["Frame1.jpg", "frame2.png", "frame9.bmp",
                                              "frame10.png", "frame100.PNG"]
    root = image_folder(tmp_path / "clip", names)
    (root / "notes.txt").write_text("not an image\n")
    (root / ".frame0.png").write_bytes(b"macOS resource fork")
    seq = read_images(root, fps=10.0)
    assert seq.stamp_source == "fps" and len(seq) == 5
    np.testing.assert_allclose(seq.timestamps, np.arange(5) / 10.0)
    assert [grey(seq[i]) for i in range(5)] == [2, 1, 4, 0, 3]  # written order of the names
    assert seq.gt_poses is None and seq[0].depth is None and seq[0].T_wc is None


def test_numeric_names_are_timestamps_in_seconds(tmp_path):
    stamps = ["1305031102.175304", "1305031102.211214", "1305031102.0"]
    root = image_folder(tmp_path / "clip", [f"{s}.png" for s in stamps])
    seq = read_images(root)
    assert seq.stamp_source == "file names"
    np.testing.assert_array_equal(seq.timestamps, sorted(float(s) for s in stamps))
    assert [grey(seq[i]) for i in range(3)] == [2, 0, 1]


def test_nanosecond_names_are_divided_by_1e9(tmp_path):
    ns = [1403636579763555584, 1403636579813555456, 1403636579863555584]
    root = image_folder(tmp_path / "clip", [f"{v}.png" for v in ns])
    seq = read_images(root)
    assert seq.stamp_source == "file names"
    np.testing.assert_array_equal(seq.timestamps, [v / 1e9 for v in ns])
    assert np.all(np.diff(seq.timestamps) > 0.049)


def test_frame_numbers_are_not_seconds(tmp_path):
    root = image_folder(tmp_path / "clip", [f"{k:06d}.png" for k in range(1, 5)])
    seq = read_images(root, fps=25.0)
    assert seq.stamp_source == "fps"
    np.testing.assert_allclose(seq.timestamps, np.arange(1, 5) / 25.0)
    every_5th = image_folder(tmp_path / "sub", [f"{k:05d}.png" for k in (0, 5, 10)])
    np.testing.assert_allclose(read_images(every_5th, fps=30.0).timestamps, [0, 5 / 30, 10 / 30])


def test_two_names_on_one_stamp_are_an_error(tmp_path):
    root = image_folder(tmp_path / "clip", ["1.50.png", "1.5.jpg", "2.png"])
    with pytest.raises(ValueError, match=r"1\.5.* and 1\.50.* are one timestamp") as e:
        read_images(root)
    assert "\n" not in str(e.value)
    named = image_folder(tmp_path / "named", ["frame_0001.png", "frame_0001.JPG",
                                               "frame_0002.png"])
    with pytest.raises(ValueError, match=r"frame_0001\..* and frame_0001\..* are one frame"):
        read_images(named)


def test_calibration_txt_is_read_and_undistorted_as_tum(tmp_path):
    root = image_folder(tmp_path / "clip", ["a.png", "b.png"], size=(64, 48),
                        calibration="# fx fy cx cy\n60 61 31.5 23.5\n")
    seq = read_images(root)
    np.testing.assert_allclose(np.asarray(seq.intrinsics.K),
                               [[60, 0, 31.5], [0, 61, 23.5], [0, 0, 1]])
    assert seq.intrinsics.size == (64, 48) and seq.distortion is None
    (root / "calibration.txt").write_text("60 61 31.5 23.5 -0.2 0.05 0.001 0.001\n")
    und = read_images(root)
    assert und.distortion is None and und[1].rgb.shape == (48, 64, 3)
    assert not np.allclose(np.asarray(und.intrinsics.K), np.asarray(seq.intrinsics.K))
    (root / "calibration.txt").write_text("60 61 31.5\n")
    with pytest.raises(ValueError, match="calibration.txt must hold one line .* guessed"):
        read_images(root)


def test_intrinsics_argument_wins(tmp_path):
    root = image_folder(tmp_path / "clip", ["a.png"], calibration=None)
    intr = Intrinsics.create(9.0, 9.5, 3.25, 2.75, 8, 6)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        seq = read_images(root, intrinsics=intr)
    np.testing.assert_array_equal(np.asarray(seq.intrinsics.K), np.asarray(intr.K))
    with pytest.raises(ValueError, match="intrinsics are for"):
        read_images(root, intrinsics=Intrinsics.create(9.0, 9.5, 3.25, 2.75, 16, 12))


def test_without_calibration_the_guess_warns_naming_calibration_txt(tmp_path):
    root = image_folder(tmp_path / "clip", ["a.png", "b.png"], size=(40, 30), calibration=None)
    with pytest.warns(UserWarning, match=r"no calibration.txt .* fx = fy = 48 .*calibration.txt"):
        seq = read_images(root)
    np.testing.assert_allclose(np.asarray(seq.intrinsics.K),
                               [[48, 0, 19.5], [0, 48, 14.5], [0, 0, 1]])


def test_images_subfolder_and_empty_folder(tmp_path):
    root = tmp_path / "clip"
    image_folder(root / "images", ["x1.jpg", "x2.jpg"], calibration=None)
    (root / "calibration.txt").write_text("100 100 3.5 2.5\n")
    assert len(read_images(root)) == 2
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "readme.txt").write_text("no frames here\n")
    with pytest.raises(ValueError, match=r"images: no .*\.png.* images in .*empty") as e:
        read_images(empty)
    assert "\n" not in str(e.value)
    with pytest.raises(FileNotFoundError, match="is not a folder"):
        read_images(tmp_path / "nope")


def test_an_image_of_another_size_fails_when_the_folder_opens(tmp_path):
    """Sizes come from the headers at open time (a run stops before it starts); a file whose
    header cannot be read is left to the frame that loads it."""
    root = image_folder(tmp_path / "clip", ["f1.png", "f2.png", "f3.png"])
    assert cv2.imwrite(str(root / "f2.png"), np.zeros((12, 16, 3), np.uint8))
    with pytest.raises(ValueError, match=r"f2.png is 16x12, .*first image \(f1.png\) is 8x6"):
        read_images(root)
    (root / "f2.png").write_bytes(b"not a png")
    seq = read_images(root)
    with pytest.raises(ValueError, match="cannot read image"):
        seq[1]


def test_groundtruth_is_matched_when_names_are_stamps(tmp_path, make_seq):
    seq = make_seq(n=4, depth=False)
    tum = write_tum(seq, tmp_path / "tum")
    plain = tmp_path / "plain"
    (tum / "rgb").rename(plain)
    for f in ("calibration.txt", "groundtruth.txt"):
        (tum / f).rename(plain / f)
    back = read_images(plain)
    np.testing.assert_allclose(back.timestamps, seq.timestamps, atol=1e-6)
    np.testing.assert_allclose(back.gt_poses, seq.gt_poses, atol=1e-6)
    np.testing.assert_allclose(back[2].T_wc, seq.gt_poses[2], atol=1e-6)
    np.testing.assert_allclose(back[3].rgb, seq[3].rgb, atol=0.5 / 255 + 1e-6)


def test_open_sequence_detects_plain_folders_after_tum(tmp_path, make_seq):
    tum = write_tum(make_seq(n=3), tmp_path / "tum")
    for f in ("rgb/a.png", "b.png"):  # images beside rgb.txt do not make it a plain folder
        assert cv2.imwrite(str(tum / f), np.zeros((24, 32, 3), np.uint8))
    assert type(open_sequence(tum)) is TUMSequence
    plain = image_folder(tmp_path / "plain", ["1.png", "2.png"])
    assert type(open_sequence(plain)) is ImageFolderSequence
    nested = tmp_path / "nested"
    image_folder(nested / "rgb", ["1.png", "2.png"], calibration=None)
    with pytest.warns(UserWarning, match="calibration.txt"):
        assert len(open_sequence(nested)) == 2
    (tmp_path / "notes").mkdir()
    with pytest.raises(ValueError, match=r"not a TUM .* or a folder of images"):
        open_sequence(tmp_path / "notes")
