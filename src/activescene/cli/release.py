"""The verbs that make a trained run a release: ``calibrate`` (its decision rules on val), ``convert`` and
``bundle`` (its weights inside the package, as a named model)."""

from __future__ import annotations

import argparse
from pathlib import Path

from activescene.cli.args import (
    DEVICE_HELP,
    device_name,
    path_arg,
    positive_int,
    refuse_inside_inputs,
)
from activescene.errors import ConfigError


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``calibrate``, ``convert`` and ``bundle`` to the parser's sub-commands."""
    p = sub.add_parser("calibrate", help="choose a trained model's decision rules on val parts (--write keeps them)")
    p.add_argument("model", help="a run folder, a model folder or a bundled model's name")
    p.add_argument("--data", required=True, type=path_arg, nargs="+", help="val parts (never a test part)")
    p.add_argument(
        "--rule",
        default="list-threshold",
        help="list-threshold (default: where the listing stops, the parts pooled), pose-sigma (how far a "
        "model with odometry trusts its own pose estimates) or register (scan matching on or off); "
        "docs/evaluation.md",
    )
    p.add_argument(
        "--max-scenes",
        type=positive_int,
        help="only the first N scenes of each part (default: all for "
        "list-threshold, 100 for pose-sigma, 200 for register)",
    )
    p.add_argument(
        "--exact-motion",
        action="store_true",
        help="pose-sigma: tell the exact motion (no odometry error; for analysis, never with --write)",
    )
    p.add_argument("--device", type=device_name, default="cpu", help=DEVICE_HELP)
    p.add_argument("--write", action="store_true", help="store the best in the model's model.json")
    p.add_argument("--force", action="store_true", help="with --write, also into a model bundled with the package")
    p.add_argument("--out", type=path_arg, help="also write the table (tables.md) and the figures (RULE.json) here")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_calibrate)

    p = sub.add_parser(
        "convert",
        help="a trained scene_map model with the current view's depth kept in its embedding "
        "(pixel -> class read at each pixel's surface; no training), written as a run",
    )
    p.add_argument("model", help="a run folder, a model folder or a bundled model's name (a scene_map model)")
    p.add_argument("--view-depth", type=positive_int, required=True, help="pixels a side of the kept depth (e.g. 64)")
    p.add_argument("--out", type=path_arg, required=True, help="run folder to write (OUT/checkpoint/)")
    p.set_defaults(func=cmd_convert)

    p = sub.add_parser("bundle", help="ship a trained run's weights inside the package, as a named model")
    p.add_argument("run", type=path_arg, help="run folder (its newest complete checkpoint)")
    p.add_argument("--name", default="cpu-small", help="the bundled model's name (default cpu-small)")
    p.add_argument("--evaluation", type=path_arg, help="tables.md to ship beside it (default RUN/eval/tables.md)")
    p.add_argument("--command", dest="train_command", help="how the run was trained, recorded in provenance.json")
    p.add_argument("--force", action="store_true", help="replace a bundled model of that name (the shipped ones too)")
    p.set_defaults(func=cmd_bundle)


def cmd_calibrate(args: argparse.Namespace) -> int:
    from activescene.evaluate import calibrate as cal
    from activescene.models.io import load

    if args.rule not in cal.RULES:
        raise ConfigError(f"--rule: expected one of {', '.join(cal.RULES)}, got {args.rule!r}")
    if args.exact_motion and (args.rule != "pose-sigma" or args.write):
        raise ConfigError(
            "--exact-motion: only for --rule pose-sigma, and never with --write (it scores a motion "
            "no robot has; choose with its error)"
        )
    if args.write and not args.force:  # refused before the work, not after it
        cal.check_writable(args.model)
    if args.out:
        from activescene.locks import make_folder

        make_folder(args.out, create=False, what="--out")  # before the work: a bad --out fails at once
        refuse_inside_inputs(args.out, data=args.data, models=(args.model,))
    loaded = load(args.model, args.device)
    model = loaded.model
    progress = not args.quiet
    if args.rule == "list-threshold":
        curve = cal.listing_curve(model, args.data, max_scenes=args.max_scenes, device=args.device, progress=progress)
        table, best, field = cal.curve_table(curve), curve["best"], "list_threshold"
        said = f"best threshold {best} (the model has {curve['current']})"
    elif args.rule == "pose-sigma":
        curve = cal.pose_sigma_curve(
            model,
            args.data,
            list(cal.POSE_SIGMAS),
            args.max_scenes or 100,
            progress=progress,
            odometry_noise=0.0 if args.exact_motion else None,
        )
        table, best, field = cal.pose_sigma_table(curve), tuple(curve["best"]), "scene_map.pose_sigma"
        said = f"best pose_sigma {list(best)} (the model has {list(model.config.scene_map.pose_sigma)})"
    else:
        curve = cal.register_curve(model, args.data, max_scenes=args.max_scenes or 200, progress=progress)
        table, best, field = cal.register_table(curve), curve["register"], "scene_map.register"
        said = (
            f"best: scan matching {'on' if best else 'off'} (the model has it "
            f"{'on' if model.config.scene_map.register else 'off'}); when on, it matches at the constants of "
            f"activescene.models.registration (overlap {curve['constants'][0]:g}, cap {curve['constants'][1]:g} "
            "m), whichever candidate won"
        )
    if args.out:  # the files before the table: a closed pipe on stdout loses nothing
        import json

        from activescene.data.shards import atomic_write_text
        from activescene.locks import make_folder

        out = make_folder(args.out, what="--out")
        atomic_write_text(out / "tables.md", table + "\n")
        atomic_write_text(out / f"{args.rule}.json", json.dumps(curve, indent=1) + "\n")
    if args.write:
        folder = cal.set_decoding(args.model, {field: best}, force=args.force, step=loaded.step)
    print(table)
    if args.out:
        print(f"wrote {out / 'tables.md'} and {out / (args.rule + '.json')}")
    if args.write:
        print(f"wrote model.{field} {best} into {folder / 'model.json'} (checksums re-written)")
        if args.rule == "register" and best:
            print(f"note: {said.split('; ', 1)[1]}")
    else:
        print(f"{said}; --write stores it in the model")
    return 0


def cmd_convert(args: argparse.Namespace) -> int:
    from activescene.models.convert import write_view_depth_run

    refuse_inside_inputs(args.out, models=(args.model,) if Path(args.model).is_dir() else ())
    folder, model, step = write_view_depth_run(args.model, args.view_depth, args.out)
    print(
        f"wrote {folder}: {args.model} with model.scene_map.view_depth {args.view_depth} (embedding "
        f"{model.embedding_size} numbers, step {step}; no weight trained)"
    )
    return 0


def cmd_bundle(args: argparse.Namespace) -> int:
    from activescene.bundle import bundle

    folder = bundle(args.run, args.name, args.evaluation, args.train_command, force=args.force)
    print(f"bundled {args.run} as {args.name!r} in {folder}")
    return 0
