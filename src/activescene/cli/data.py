"""The dataset verbs: ``generate``, ``generate-suite``, ``verify``, ``show`` and ``demo``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from activescene.cli.args import (
    add_dataset_options,
    count_int,
    dataset_config,
    nonempty,
    path_arg,
    positive_int,
    refuse_inside_inputs,
)
from activescene.errors import ConfigError
from activescene.scene.types import PARTS, SPLITS


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``generate``, ``generate-suite``, ``verify``, ``show``, ``demo`` to the parser's sub-commands."""
    p = sub.add_parser("generate", help="render one split/part of a dataset into tar shards (resumable)")
    add_dataset_options(p)
    p.add_argument(
        "--split",
        required=True,
        choices=list(SPLITS),
        help="the kind of scene: clear (objects alone), occluded (a wall slab among them) or cluttered "
        "(occluders among objects spread over the room, seen from the lattice rig; docs/world.md)",
    )
    p.add_argument(
        "--part",
        required=True,
        choices=list(PARTS),
        help="the role of the scenes: train, val (validation: curves, choices, sweeps) or test (the final tables only)",
    )
    p.add_argument("--scenes", required=True, type=positive_int, help="number of scenes in this split/part")
    p.set_defaults(func=cmd_generate)

    p = sub.add_parser("generate-suite", help="both splits: train, val and test (the thesis: 20,000 and 1,000 test)")
    add_dataset_options(p)
    p.add_argument("--train", type=count_int, default=20000, help="training scenes per split (default 20000)")
    p.add_argument("--val", type=count_int, default=500, help="validation scenes per split (default 500)")
    p.add_argument("--test", type=count_int, default=1000, help="test scenes per split (default 1000)")
    p.set_defaults(func=cmd_generate_suite)

    p = sub.add_parser("verify", help="re-read every shard; check checksums, schema and arrays")
    p.add_argument("path", type=path_arg, help="dataset folder or one shard")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_verify)

    p = sub.add_parser("show", help="contact sheet of one scene (RGB, depth, mask, top-down map)")
    p.add_argument("path", type=path_arg, help="dataset folder or one shard")
    p.add_argument("--scene", type=nonempty, help="scene id, e.g. occluded-train-000003 (default: the first)")
    p.add_argument("--out", type=path_arg, help="PNG to write (default: runs/show/SCENE_ID.png)")
    p.add_argument(
        "--rerun",
        type=path_arg,
        help="write a 3D Rerun recording (.rrd) of the scene (the viz extra); the contact sheet too only with --out",
    )
    p.set_defaults(func=cmd_show)

    p = sub.add_parser("demo", help="a fresh scene, a trained model watching it, one picture of what it answers")
    p.add_argument("--model", default="cpu-small", help="a bundled model (default cpu-small) or a run folder")
    p.add_argument("--out", type=path_arg, default=Path("runs/demo"), help="folder for demo.png (default runs/demo)")
    p.add_argument("--seed", type=count_int, help="the scene's seed (default: a fresh one)")
    p.add_argument(
        "--rerun",
        type=path_arg,
        help="also write a 3D Rerun recording (.rrd): frames, depth in the room, "
        "true and estimated camera, the model's map and listing (the viz extra)",
    )
    p.set_defaults(func=cmd_demo)


def _summary(manifest: dict) -> str:
    done = manifest["scenes_written"]
    rate = manifest["_generated"] / manifest["_elapsed_s"] if manifest["_elapsed_s"] > 0 else 0.0
    views = manifest["config"]["scene"]["camera"]["views"]
    state = "complete" if manifest["complete"] else f"{len(manifest['shards'])}/{manifest['num_shards']} shards"
    return (
        f"{manifest['split']}/{manifest['part']}: {done} scenes on disk ({state}), "
        f"{manifest['bytes'] / max(done, 1) / 1e6:.3f} MB/scene; this run {manifest['_generated']} scenes "
        f"in {manifest['_elapsed_s']:.1f} s ({rate:.2f} scenes/s, {rate * views:.0f} images/s)"
    )


def cmd_generate(args: argparse.Namespace) -> int:
    from activescene.data.generate import generate

    config = dataset_config(args, args.split)
    manifest = generate(
        args.out, args.split, args.part, args.scenes, config, args.seed, args.workers, args.shards, not args.quiet
    )
    print(_summary(manifest))
    strangers = _warn_strangers(manifest)
    print(f"wrote {Path(args.out) / args.split / args.part}")
    return 1 if strangers else 0


def cmd_generate_suite(args: argparse.Namespace) -> int:
    from activescene.data.generate import generate, plan_part

    config = dataset_config(args)
    counts = {"train": args.train, "val": args.val, "test": args.test}
    if not any(counts.values()):
        raise ConfigError("generate-suite: --train, --val and --test are all 0; nothing to generate")
    for split in ("clear", "occluded"):  # every part's checks before the first scene is rendered
        for part, count in counts.items():
            if count:
                plan_part(args.out, split, part, count, config, args.seed, args.workers, args.shards, f"--{part}")
    strangers = 0
    for split in ("clear", "occluded"):
        for part, count in (("train", args.train), ("val", args.val), ("test", args.test)):
            if count == 0:
                continue
            manifest = generate(
                args.out, split, part, count, config, args.seed, args.workers, args.shards, not args.quiet
            )
            print(_summary(manifest))
            strangers += _warn_strangers(manifest)
    print(f"wrote {args.out}")
    return 1 if strangers else 0


def _warn_strangers(manifest: dict) -> int:
    """Warn of each ``.tar`` in a part's folder that is no shard of it (never removed); how many."""
    for stranger in manifest.get("_strangers", []):
        print(
            f"warning: {stranger}: a shard that is no shard of this part (verify reports it); move it away",
            file=sys.stderr,
        )
    return len(manifest.get("_strangers", []))


def cmd_verify(args: argparse.Namespace) -> int:
    from activescene.data.verify import verify

    report = verify(args.path, progress=not args.quiet and sys.stderr.isatty())  # a bar on a terminal only
    for problem in report.problems:
        print(f"FAIL {problem}")
    status = "OK" if report.ok else f"{len(report.problems)} problem(s)"
    print(f"{args.path}: {report.shards} shards, {report.scenes} scenes checked: {status}")
    return 0 if report.ok else 1


def cmd_show(args: argparse.Namespace) -> int:
    from activescene.data.read import read_scene, read_scenes
    from activescene.data.show import contact_sheet

    if args.rerun:
        from activescene.viewer import check_rrd_path, rerun_sdk

        check_rrd_path(args.rerun)
        rerun_sdk()  # the SDK is there before the scene is read

    refuse_inside_inputs(args.out, data=(args.path,))
    refuse_inside_inputs(args.rerun, "--rerun", data=(args.path,))
    record = read_scene(args.path, args.scene) if args.scene else next(iter(read_scenes(args.path)))
    if args.rerun:
        from activescene.viewer import open_command, record_scene

        print(f"wrote {record_scene(record, args.rerun)} (open it with: {open_command(args.rerun)})")
        if args.out is None:
            return 0
    out = (
        args.out or Path("runs") / "show" / f"{record.key}.png"
    )  # beside the other commands' outputs, not in the working folder
    print(f"wrote {contact_sheet(record, out)}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from activescene.demo import run_demo
    from activescene.locks import make_folder
    from activescene.query import load_model

    make_folder(args.out, create=False)  # before the model loads: a bad --out fails at once
    refuse_inside_inputs(args.out, models=(args.model,) if Path(str(args.model)).is_dir() else ())
    refuse_inside_inputs(args.rerun, "--rerun")
    if args.rerun:
        from activescene.viewer import check_rrd_path, rerun_sdk

        check_rrd_path(args.rerun)
        rerun_sdk()
    result = run_demo(load_model(args.model), Path(args.out) / "demo.png", args.seed, rerun=args.rerun)
    print("\n".join(result.answers))
    print(f"picture: {result.picture.resolve()}")
    if args.rerun:
        from activescene.viewer import open_command

        print(f"3D recording: {Path(args.rerun).resolve()} (open it with: {open_command(args.rerun)})")
    return 0
