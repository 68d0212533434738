from gr_jax.cli import main


def test_pretrain_bad_config_is_a_clear_error(tmp_path, capsys):
    assert main(["pretrain", "--out", str(tmp_path / "o"), "--config",
                 str(tmp_path / "nope.yaml")]) == 2
    assert "nope.yaml" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("steps: 10\nbogus: 1\n")
    assert main(["pretrain", "--out", str(tmp_path / "o"), "--config", str(bad)]) == 2
    assert "bogus" in capsys.readouterr().err
    assert main(["pretrain", "--out", str(tmp_path / "o"), "--config", str(bad),
                 "--resume"]) == 2
    assert "--config" in capsys.readouterr().err


def test_pretrain_resume_without_run_is_a_clear_error(tmp_path, capsys):
    assert main(["pretrain", "--out", str(tmp_path), "--resume"]) == 2
    assert "progress.json" in capsys.readouterr().err


def test_pretrain_resume_takes_set_as_overrides(tmp_path, capsys):
    from gr_jax.models.commands import set_overrides
    assert set_overrides(["ema_decay=0.999", "augment.grayscale=0.25", "lr=2.0e-4"]) == {
        "ema_decay": 0.999, "augment": {"grayscale": 0.25}, "lr": 2e-4}
    # accepted with --resume (the run is what is missing here), unlike --config
    assert main(["pretrain", "--out", str(tmp_path), "--resume", "--set",
                 "ema_decay=0.999"]) == 2
    assert "progress.json" in capsys.readouterr().err
