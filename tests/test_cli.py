"""The command line's contract: argument parsing, config flags and one-line errors.

Nothing here runs a pipeline: every error must come before a sequence or model is loaded,
which `no_heavy_work` turns into a test failure.
"""

import jax
import pytest

import gr_jax.data
import gr_jax.data.commands
import gr_jax.models.pretrain
from gr_jax import cli
from gr_jax.cli import build_parser, main
from gr_jax.cli_config import config_from_args
from gr_jax.models.depth_model import DepthModel

SEQ = "synthetic:val/x"


@pytest.fixture(autouse=True)
def no_heavy_work(monkeypatch):
    def boom(*a, **k):
        raise AssertionError("a sequence or model was loaded before the error")

    monkeypatch.setattr(gr_jax.data, "open_sequence", boom)
    monkeypatch.setattr(DepthModel, "load", boom)
    monkeypatch.setenv("GR_JAX_NO_JIT_CACHE", "1")


def one_error_line(capsys, prog: str) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"gr-jax {prog}: error: "), err
    return lines[0]


def test_set_is_repeatable_and_never_swallows_the_sequence(tmp_path):
    argv = ["run", "--set", "refine.lr=1e-4", "PATH", "--out", "X", "--set",
            "refine.frame_steps=2", "--config", "experiments/configs/paper.yaml"]
    args = build_parser().parse_args(argv)
    assert args.sequence == "PATH" and args.out == "X"
    assert args.set == ["refine.lr=1e-4", "refine.frame_steps=2"]
    cfg = config_from_args(args)
    assert (cfg.refine.lr, cfg.refine.frame_steps) == (1e-4, 2)
    assert cfg.losses.consistency_reduce == "min"
    refine = build_parser().parse_args(["refine", "--set", "model=m", "PATH", "--out", "X"])
    assert refine.sequence == "PATH" and config_from_args(refine).model == "m"
    assert build_parser().parse_args(["run", "PATH", "--out", "X"]).set is None


@pytest.mark.parametrize("command", [["run", SEQ], ["refine", SEQ], ["demo"]])
@pytest.mark.parametrize("item, needles", [
    ("losses.foo=1", ["losses.foo", "alpha, automask"]),
    ("tsdf=1", ["tsdf is a section", "voxel_size"]),
    ("refine.lr=abc", ["refine.lr", "'abc'", "number"]),
    ("refine.keyframe_steps=2.7", ["refine.keyframe_steps", "2.7", "integer"]),
    ("losses.weights={shiny: 1}", ["shiny", "photometric"]),
])
def test_bad_set_is_one_line_in_every_subcommand(tmp_path, capsys, command, item, needles):
    argv = [*command, "--out", str(tmp_path / "o"), "--set", "refine.lr=1e-3", "--set", item]
    assert main(argv) == 2
    line = one_error_line(capsys, command[0])
    assert f"--set {item}" in line
    for needle in needles:
        assert needle in line
    assert not (tmp_path / "o").exists()


def test_bad_config_file_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("refine:\n  frame_steps: [1]\n")
    assert main(["run", SEQ, "--out", str(tmp_path / "o"), "--config", str(bad)]) == 2
    line = one_error_line(capsys, "run")
    assert str(bad) in line and "refine.frame_steps" in line
    assert main(["refine", SEQ, "--out", "o", "--config", str(tmp_path / "none.yaml")]) == 2
    assert "none.yaml" in one_error_line(capsys, "refine")


def test_key_value_syntax_is_checked_by_the_parser(capsys):
    assert main(["run", SEQ, "--out", "o", "--set", "refine.lr"]) == 2
    line = one_error_line(capsys, "run")
    assert "--set" in line and "KEY=VALUE" in line and "--help" in line


def test_flags_that_do_nothing_are_errors(tmp_path, capsys):
    pts = tmp_path / "p.npy"
    pts.write_bytes(b"")
    assert main(["run", SEQ, "--points", str(pts), "--out", "o"]) == 2
    assert "--trajectory" in one_error_line(capsys, "run")
    assert main(["refine", SEQ, "--trajectory", str(tmp_path / "t.txt"), "--out", "o"]) == 2
    assert "t.txt" in one_error_line(capsys, "refine")
    assert main(["demo", "--frames", "0", "--out", "o"]) == 2
    assert "positive integer" in one_error_line(capsys, "demo")


@pytest.mark.parametrize("command", ["slam", "run", "refine"])
def test_start_and_frames_reach_open_sequence_for_folders_and_synthetic(
        monkeypatch, tmp_path, capsys, command):
    asked = []

    def record(path, **kw):
        asked.append((path, kw))
        raise ValueError("opened")

    monkeypatch.setattr(gr_jax.data, "open_sequence", record)
    assert main([command, str(tmp_path), "--start", "5", "--frames", "30", "--out", "o"]) == 2
    assert main([command, SEQ, "--frames", "7", "--out", "o"]) == 2
    assert main([command, str(tmp_path), "--out", "o"]) == 2
    assert asked == [(str(tmp_path), {"start": 5, "frames": 30}),
                     (SEQ, {"start": 0, "frames": 7}),
                     (str(tmp_path), {"start": 0, "frames": None})]
    capsys.readouterr()
    assert main([command, str(tmp_path), "--start", "-1", "--out", "o"]) == 2
    assert "integer >= 0" in one_error_line(capsys, command)
    assert main([command, str(tmp_path), "--frames", "0", "--out", "o"]) == 2
    assert "positive integer" in one_error_line(capsys, command)
    assert len(asked) == 3


def test_usage_errors_are_one_line(capsys):
    assert main(["run", SEQ]) == 2
    assert "--out" in one_error_line(capsys, "run")
    assert main([]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert main(["frobnicate"]) == 2
    assert "frobnicate" in capsys.readouterr().err
    assert main(["refine", SEQ, "--out", "o", "--bogus", "1"]) == 2
    assert "unrecognized arguments: --bogus 1" in one_error_line(capsys, "refine")


@pytest.mark.parametrize("where", ["before", "after"])
def test_debug_shows_the_traceback(capsys, where):
    argv = ["run", SEQ, "--out", "o", "--set", "refine.lr=abc"]
    argv = ["--debug", *argv] if where == "before" else [*argv, "--debug"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and "ConfigError" in err
    assert err.strip().splitlines()[-1].startswith("gr-jax run: error: --set refine.lr=abc")
    assert main(argv[1:] if where == "before" else argv[:-1]) == 2
    assert "Traceback" not in one_error_line(capsys, "run")


@pytest.mark.parametrize("exc, code, needles", [
    (RuntimeError("boom\nsecond line"), 1, ["internal error", "RuntimeError: boom second line",
                                             "--debug"]),
    (KeyboardInterrupt(), 130, ["interrupted"]),
    (FileNotFoundError(2, "No such file or directory", "/x/rgb.txt"), 2,
     ["error: /x/rgb.txt: No such file or directory"]),
])
def test_exceptions_become_one_line(monkeypatch, capsys, exc, code, needles):
    def command(args):
        raise exc

    monkeypatch.setattr(gr_jax.data.commands, "make_synthetic", command)
    assert main(["make-synthetic", "--list"]) == code
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in err
    assert main(["make-synthetic", "--list", "--debug"]) == code
    err = capsys.readouterr().err
    assert "Traceback" in err and "--debug" not in err.splitlines()[-1]


def test_pretrain_takes_set(monkeypatch, tmp_path, capsys):
    seen = {}

    def fake_pretrain(out, cfg, **kw):
        seen["cfg"], seen["overrides"] = cfg, kw.get("overrides")
        return None

    monkeypatch.setattr(gr_jax.models.pretrain, "pretrain", fake_pretrain)
    argv = ["pretrain", "--out", str(tmp_path), "--set", "steps=10", "--set", "net.width=64",
            "--set", "lr=1e-4"]
    assert main(argv) == 0
    cfg = seen["cfg"]
    assert (cfg.steps, cfg.net.width, cfg.lr) == (10, 64, 1e-4) and type(cfg.steps) is int
    assert main(["pretrain", "--out", str(tmp_path)]) == 0 and seen["cfg"] is None
    capsys.readouterr()
    assert main(["pretrain", "--out", str(tmp_path), "--set", "steps=1.5"]) == 2
    assert "steps" in one_error_line(capsys, "pretrain")
    # on a resumed run --set changes settings (pretrain checks which); --config is refused
    assert main(["pretrain", "--out", str(tmp_path), "--set", "steps=1", "--resume"]) == 0
    assert seen["cfg"] is None and seen["overrides"] == {"steps": 1}
    (tmp_path / "c.yaml").write_text("steps: 3\n")
    assert main(["pretrain", "--out", str(tmp_path), "--config", str(tmp_path / "c.yaml"),
                 "--resume"]) == 2
    assert "saved config" in one_error_line(capsys, "pretrain")
    assert main(["pretrain", "--out", str(tmp_path), "--set", "bogus=1"]) == 2
    assert "bogus" in one_error_line(capsys, "pretrain")


def test_compilation_cache_goes_under_the_gr_jax_cache(monkeypatch, tmp_path):
    names = ("jax_compilation_cache_dir", "jax_persistent_cache_min_compile_time_secs")
    before = [getattr(jax.config, n) for n in names]
    monkeypatch.setenv("GR_JAX_CACHE", str(tmp_path))
    try:
        jax.config.update("jax_compilation_cache_dir", None)
        cli.enable_compilation_cache()  # GR_JAX_NO_JIT_CACHE=1 (fixture): off
        assert jax.config.jax_compilation_cache_dir is None
        monkeypatch.delenv("GR_JAX_NO_JIT_CACHE")
        cli.enable_compilation_cache()
        assert jax.config.jax_compilation_cache_dir == str(tmp_path / "jax")
        assert jax.config.jax_persistent_cache_min_compile_time_secs == cli.CACHE_MIN_COMPILE_S
        jax.config.update("jax_compilation_cache_dir", "/elsewhere")
        cli.enable_compilation_cache()  # a folder set by the caller (JAX_COMPILATION_CACHE_DIR)
        assert jax.config.jax_compilation_cache_dir == "/elsewhere"
    finally:
        for name, value in zip(names, before, strict=True):
            jax.config.update(name, value)
