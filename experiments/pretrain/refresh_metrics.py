"""Evaluate a model on the synthetic sequences its manifest has no metrics for, and add them.

    python experiments/pretrain/refresh_metrics.py gr_jax/assets/models/gr_jax_base.json \
        [more manifests] [--splits val test] [--all]

For when a split gains sequences (val went from one sequence to six on 2026-12-22): the
shipped models' manifests then list metrics for a subset. Each missing sequence is evaluated
as a finished pretraining run does (`gr_jax.models.pretrain.final_metrics`): every stride-th
frame at the sequence's own resolution, raw and median-scaled, the stride being the one the
manifest's other entries of that split used (else the run's val_stride / test_stride). The
weights are not touched; `metrics_added` in the manifest records what was added, when and at
which commit. --all re-evaluates every sequence of the splits, not only missing ones.
"""

from __future__ import annotations

import argparse
import datetime
import json
from pathlib import Path

from gr_jax.data import synthetic
from gr_jax.models.depth_model import DepthModel
from gr_jax.models.evaluate import evaluate_sequence
from gr_jax.models.pretrain import _git_commit, _write_json


def split_stride(manifest: dict, split: str) -> int:
    """The stride the manifest's `split` metrics were taken at."""
    strides = {m["stride"] for m in manifest["metrics"].get(split, {}).values() if "stride" in m}
    if len(strides) == 1:
        return strides.pop()
    if len(strides) > 1:
        raise ValueError(f"metrics of {split}: taken at several strides {sorted(strides)}")
    cfg = manifest.get("training", {}).get("pretrain_config", {})
    return int(cfg.get("val_stride" if split == "val" else "test_stride", 5))


def refresh(path: Path, splits: list[str], everything: bool) -> dict:
    """Add the missing (every, with everything) per-sequence metrics to the manifest at path;
    returns {split: [sequence, ...]} of what was evaluated."""
    model = DepthModel.load(path)
    manifest = json.loads(path.read_text())
    c = model.network.config
    added: dict[str, list[str]] = {}
    for split in splits:
        have = manifest["metrics"].setdefault(split, {})
        stride = split_stride(manifest, split)
        for name in synthetic.list_sequences(split):
            if name in have and not everything:
                continue
            seq = synthetic.load_sequence(split, name)
            have[name] = evaluate_sequence(model, seq, stride, c.min_depth, c.max_depth)
            added.setdefault(split, []).append(name)
            print(json.dumps({"model": path.stem, "split": split, "sequence": name,
                              "abs_rel": have[name]["raw"]["abs_rel"],
                              "abs_rel_median": have[name]["median_scaled"]["abs_rel"]}),
                  flush=True)
    if added:
        manifest.setdefault("metrics_added", []).append(
            {"sequences": added, "date": datetime.date.today().isoformat(),
             "git_commit": _git_commit(), "which": "every sequence" if everything else
             "the missing sequences",
             "how": "experiments/pretrain/refresh_metrics.py (weights unchanged)"})
        lines = path.read_text().splitlines()  # keep the file's indent: a small diff
        indent = len(lines[1]) - len(lines[1].lstrip()) if len(lines) > 1 else 2
        _write_json(path, manifest, indent or 2)
    return added


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("manifests", nargs="+", type=Path)
    p.add_argument("--splits", nargs="+", default=["val", "test"], choices=("val", "test"))
    p.add_argument("--all", action="store_true", help="re-evaluate every sequence")
    a = p.parse_args()
    for path in a.manifests:
        if path.suffix != ".json" or not path.is_file():
            p.error(f"{path}: expected a model manifest (.json next to its .msgpack)")
        refresh(path, a.splits, a.all)


if __name__ == "__main__":
    main()
