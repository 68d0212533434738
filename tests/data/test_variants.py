"""gr_jax.data.synthetic.variants: named tuning variants resolve to the right spec and name."""

import pytest

from gr_jax.data.synthetic import variants


@pytest.fixture
def captured(monkeypatch):
    calls = []
    monkeypatch.setattr(variants, "load_spec",
                        lambda spec, folder, **kw: calls.append(("spec", spec, folder, kw)))
    monkeypatch.setattr(variants, "load_sequence",
                        lambda split, name, **kw: calls.append(("named", split, name, kw)))
    return calls


def test_mav_variant_flies_real_motion_from_its_start(captured):
    name, _ = variants.load_named("train/room_005:400@mav20")
    assert name == "train/room_005:400@mav20"
    kind, spec, folder, kw = captured[-1]
    assert kind == "spec" and spec.motion == "mav" and spec.mav_start == 20.0
    assert spec.room_seed == 1005 and spec.exposure == 0.0  # same room, nothing else changed
    assert kw["num_frames"] == 400 and folder.name == "room_005_320x240_400_mav20"


def test_tags_combine_and_defaults_apply_to_untagged_names(captured):
    name, _ = variants.load_named("train/room_002:300@exp0.012@furnished")
    _, spec, folder, _ = captured[-1]
    assert name == "train/room_002:300@exp0.012@furnished"
    assert spec.exposure == 0.012 and spec.blur_samples == 5 and spec.style == "furnished"
    assert spec.motion == "fast"  # its own motion: only @mav changes the trajectory
    name, _ = variants.load_named("train/room_002", style="lowtex", frames=120)
    assert name == "train/room_002:120@lowtex" and captured[-1][1].style == "lowtex"
    name, _ = variants.load_named("val/mav", frames=50)  # a named sequence, not re-rendered
    assert name == "val/mav:50" and captured[-1] == ("named", "val", "mav",
                                                     {"num_frames": 50, "progress": False})


def test_bad_names_are_one_line_errors():
    for bad, match in (("train/room_005@mav", "unknown tag"), ("val/mav@mav20", "train rooms"),
                       ("train/room_005:x", "expected split/name"),
                       ("test/nope", "no sequence"),
                       ("train/room_005:400@mav95", "MH_04 .* has no window")):
        with pytest.raises(ValueError, match=match):
            variants.parse_name(bad)
