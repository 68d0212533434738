"""`gr-jax make-synthetic`: render synthetic sequences into the cache, or export TUM / EuRoC."""

from __future__ import annotations

import argparse
from pathlib import Path

FORMATS = ("cache", "tum", "euroc")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "make-synthetic", help="render synthetic sequences (cache, or export as TUM / EuRoC)",
        description="Render named synthetic sequences. `--list` prints every split and name; "
                    "`--name all` takes the whole split. With --format tum|euroc each sequence "
                    "is written to OUT/<name>/ and reads back through the real readers.")
    p.add_argument("--list", action="store_true", help="list splits and sequence names")
    p.add_argument("--split", choices=("train", "val", "test"), default="test")
    p.add_argument("--name", action="append", help="sequence name (repeatable) or 'all'")
    p.add_argument("--format", choices=FORMATS, default="cache",
                   help="cache: render into the cache only (default)")
    p.add_argument("--out", help="output folder (required for tum / euroc)")
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--frames", type=int, help="number of frames (default: the sequence's own)")
    p.add_argument("--preview", metavar="PNG",
                   help="also write a picture grid (RGB over depth, one frame each)")
    p.set_defaults(func=make_synthetic)


def _names(split: str, requested: list[str] | None) -> list[str]:
    from gr_jax.data.synthetic import list_sequences

    available = list_sequences(split)
    if not requested:
        raise ValueError(f"--name: give a name or 'all'; {split} has {', '.join(available)}")
    if "all" in requested:
        return available
    unknown = [n for n in requested if n not in available]
    if unknown:
        raise ValueError(f"--name: {split} has no {', '.join(unknown)}; "
                         f"choose from {', '.join(available)}")
    return list(requested)


def make_synthetic(args: argparse.Namespace) -> int:
    from gr_jax.data.synthetic import list_sequences, load_sequence
    from gr_jax.data.synthetic.dataset import sequence_folder

    if args.list:
        for split in ("train", "val", "test"):
            print(f"{split}: {' '.join(list_sequences(split))}")
        return 0
    if args.format != "cache" and not args.out:
        raise ValueError(f"--out: required with --format {args.format}")
    names = _names(args.split, args.name)
    done = []
    for name in names:
        seq = load_sequence(args.split, name, width=args.width, height=args.height,
                            num_frames=args.frames)
        if args.format == "cache":
            where = sequence_folder(args.split, name, args.width, args.height, len(seq))
        elif args.format == "tum":
            from gr_jax.data.tum import write_tum

            where = write_tum(seq, Path(args.out) / name, progress=True)
        else:
            from gr_jax.data.euroc import write_euroc

            where = write_euroc(seq, Path(args.out) / name, progress=True)
        print(f"{args.split}/{name}: {len(seq)} frames -> {where}")
        done.append(seq)
    if args.preview:
        from gr_jax.data.synthetic.preview import preview_grid

        print(f"preview -> {preview_grid(done, args.preview)}")
    return 0
