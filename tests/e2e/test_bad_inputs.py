"""Every bad input of bad_inputs.CASES: exit code 2, one `gr-jax CMD: error: ...` line naming
what is wrong, no traceback, and no metrics.json (a failed run never looks finished)."""

from __future__ import annotations

import json

import pytest
from bad_inputs import CASES, Inputs, argv_with_out

from gr_jax.cli import main


def message_lines(err: str) -> list[str]:
    """stderr without the progress bars (tqdm redraws with carriage returns, closed by \\n)."""
    return [ln for ln in err.split("\n") if ln.strip() and "\r" not in ln]


@pytest.fixture
def inputs(tum_dir, euroc_dir, estimate, tmp_path) -> Inputs:
    return Inputs(tum_dir, euroc_dir, estimate.trajectory, estimate.observations, tmp_path)


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input_is_one_line(case, inputs, capsys):
    """One line, exit 2; a run that fails after it started also removes the metrics.json an
    earlier run left in the same --out (the folder must not look complete)."""
    argv = argv_with_out(case, inputs)
    stale = inputs.work / "out" / "metrics.json"
    if case.mid_run:
        stale.parent.mkdir()
        stale.write_text(json.dumps({"sequence": "an earlier run"}))
    code = main(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    lines = message_lines(err)
    assert len(lines) == 1, err
    assert lines[0].startswith(f"gr-jax {argv[0]}: error: "), lines[0]
    assert case.phrase.lower() in lines[0].lower(), lines[0]
    assert code == 2, lines[0]
    assert not stale.exists() and not stale.with_name("metrics.json.tmp").exists()


def test_debug_adds_the_traceback(inputs, capsys):
    argv = argv_with_out(CASES[0], inputs)
    assert main(["--debug", *argv]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and err.strip().splitlines()[-1].startswith("gr-jax run: error:")
