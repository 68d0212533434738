"""Export the latest checkpoint of a pretraining run (finished or still running) as a model.

    python experiments/pretrain/export_checkpoint.py /work/runs/pretrain_base \
        [--name gr_jax_base] [--to gr_jax/assets/models] [--no-test]
        [--weights auto|best|average|live]

Reads RUN/progress.json (config, step) and RUN/state.msgpack (written every checkpoint_every
steps) and takes the weights a finished run would export (`auto`): the best val step's with
select_best, else the moving average with ema_decay, else the live ones; evaluates them on
val (and test) like a finished run does, and writes RUN/<name>.{msgpack,
json} (a finished run's own export of the same step is reused, not re-evaluated); --to also
copies both files there. The manifest's `training` gains `status`
("finished" or "snapshot at step S of N"), `resume` (the command that continues the run) and
the run's validation history. The run itself is not touched; it may keep training.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from gr_jax.models import checkpoint
from gr_jax.models.depth_model import DepthModel
from gr_jax.models.pretrain import (
    PretrainConfig,
    _default_source,
    _judge,
    _saved_best,
    export_model,
    export_weights,
    init_state,
    load_average,
    train_sequence_names,
    training_functions,
)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run")
    p.add_argument("--name", default="gr_jax_base")
    p.add_argument("--to", help="folder to copy <name>.msgpack / .json into")
    p.add_argument("--no-test", action="store_true")
    p.add_argument("--weights", choices=("auto", "best", "average", "live"), default="auto")
    args = p.parse_args()
    run = Path(args.run)
    if not (run / "progress.json").is_file():
        p.error(f"{run}: no progress.json (not a pretraining run folder)")
    saved = json.loads((run / "progress.json").read_text())
    cfg = PretrainConfig.from_dict(saved["config"])
    network, optimizer, _, _ = training_functions(cfg)
    # progress.json is written right after state.msgpack; a checkpoint in between is stale
    # by at most one interval, and state.step says which step it holds.
    state = checkpoint.load(run / "state.msgpack", init_state(cfg, network, optimizer))
    source = _default_source(cfg)
    names = train_sequence_names(cfg, source)
    step = int(state.step)
    weights, best_step = pick_weights(run, cfg, state, args.weights,
                                      list(source.list_sequences("val")))
    stem = run / args.name
    done = stem.with_suffix(".json")
    done_training = json.loads(done.read_text())["training"] if done.is_file() else {}
    if done_training.get("steps") == step and step >= cfg.steps and args.weights == "auto" \
            and done_training.get("selected_step") == best_step:
        model = DepthModel.load(stem)  # the run exported this step itself: keep its metrics
    else:
        model = export_model(run, args.name, cfg, source, state.replace(params=weights), names,
                             saved["train_frames"], float(saved["wall_s"]), not args.no_test,
                             best_step=best_step)
    history = [json.loads(r) for r in (run / "history.jsonl").read_text().splitlines()]
    training = dict(model.manifest["training"])
    training.update(
        status="finished" if step >= cfg.steps else f"snapshot at step {step} of {cfg.steps}",
        weights=args.weights if args.weights != "auto" else (
            "best" if best_step is not None else "average" if cfg.ema_decay > 0 else "live"),
        resume=f"nice -n 19 python experiments/pretrain/train_base.py --out {run} --resume "
               f"[--steps N: train on to step N on a cosine stretched to N] (or: gr-jax "
               f"pretrain --out {run} --resume --name {args.name} [--steps N])",
        history=[r for r in history if r["step"] <= step])
    model.save(stem, training=training)
    if args.to:
        for suffix in (".msgpack", ".json"):
            shutil.copy2(stem.with_suffix(suffix), Path(args.to) / f"{args.name}{suffix}")
    print(json.dumps({"step": step, "of": cfg.steps, "wall_s": saved["wall_s"],
                      "model": str(stem)}))


def pick_weights(run: Path, cfg: PretrainConfig, state, which: str, val_names: list[str]):
    """(params, best step or None) of `which` weights of the run at its checkpoint; auto: what
    the run itself exports (`export_weights`); a best val step counts if it was judged on
    val_names or saved before val sequences were recorded."""
    step = int(state.step)
    if which == "auto":
        return export_weights(run, cfg, state, val_names)
    if which == "best":
        best = _saved_best(run, step, _judge(cfg, val_names), legacy_ok=True)
        if best["step"] is None:
            raise SystemExit(f"{run}: no best val step saved on val {val_names} (select_best "
                             "off, none yet, or judged on other val sequences)")
        return checkpoint.load(run / best["file"], state.params), best["step"]
    if which == "average":
        return load_average(run, state.params, step)[0], None
    return state.params, None


if __name__ == "__main__":
    main()
