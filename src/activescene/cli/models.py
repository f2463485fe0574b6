"""The model verbs: ``train``, ``evaluate`` and ``few-shot`` (``calibrate``, ``convert``, ``bundle``: ``release``)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from activescene.cli.args import (
    DEVICE_HELP,
    bootstrap_count,
    count_int,
    device_name,
    path_arg,
    positive_int,
    refuse_inside_inputs,
)
from activescene.errors import ActivesceneError, ConfigError
from activescene.scene.types import SPLITS


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add the model verbs (``train``, ``evaluate``, ``few-shot``) to the parser's sub-commands."""
    p = sub.add_parser("train", help="train a scene-understanding model (CPU, GPU or torchrun)")
    p.add_argument("--config", type=path_arg, help="YAML/JSON run config (model and train sections)")
    p.add_argument("--out", type=path_arg, default=Path("runs/train"), help="run folder (default runs/train)")
    p.add_argument("--resume", type=path_arg, help="continue the run in this folder exactly where it stopped")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--stop-at",
        type=positive_int,
        help="stop after this many updates (with a checkpoint) while the schedule follows train.updates: "
        "a time slice of a longer run, continued with --resume",
    )
    p.add_argument(
        "--print-config",
        action="store_true",
        help="print every field of the run config in effect (file and overrides), with its default and "
        "doc, and exit without training",
    )
    p.add_argument("overrides", nargs="*", help="key=value overrides, e.g. train.updates=100 model.encoder=cnn")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("evaluate", help="docs/evaluation.md metrics with 95%% intervals; thesis-style tables")
    p.add_argument(
        "runs",
        nargs="+",
        type=path_arg,
        help="run folder(s) made by train, model folders or bundled names (cpu-small); a folder also gets its own "
        "tables in FOLDER/eval",
    )
    p.add_argument("--data", type=path_arg, help="dataset root with SPLIT/PART, or one test or val folder")
    p.add_argument(
        "--combine",
        action="store_true",
        help="join the runs' own eval/metrics.json into --out, reading no data (runs evaluated at different times)",
    )
    p.add_argument(
        "--paired",
        action="store_true",
        help="two runs A B on the same clips of one --data part: A minus B per stream with a paired 95%% interval",
    )
    p.add_argument(
        "--against",
        type=path_arg,
        help="another rendering of the --data part's scenes (the same "
        "--seed and scene settings, another --renderer): each run on --data minus on it, per stream, "
        "paired per scene (the renderer gap)",
    )
    p.add_argument(
        "--part",
        choices=["test", "val"],
        help="test (the final tables, default) or val (for choices and sweeps), under a dataset root",
    )
    p.add_argument("--allow-incomplete", action="store_true", help="evaluate a part whose generation is unfinished")
    p.add_argument("--out", type=path_arg, help="also write the combined metrics.json and tables.md here")
    p.add_argument("--batch-size", type=positive_int, default=32)
    p.add_argument("--bootstrap", type=bootstrap_count, default=1000, help="bootstrap resamples (default 1000)")
    p.add_argument("--seed", type=count_int, default=0, help="seed of the evaluation clips and the bootstrap")
    p.add_argument("--workers", type=count_int, default=0, help="data-loader workers")
    p.add_argument("--device", type=device_name, default="cpu", help=DEVICE_HELP)
    p.add_argument("--max-scenes", type=positive_int, help="only the first N scenes of each part")
    p.add_argument(
        "--sensor-noise",
        default="none",
        metavar="MODEL",
        help="see the frames through a depth camera's errors: none (default), kinect, or kinect@LEVEL "
        "(e.g. kinect@2, twice the noise; docs/world.md); the tables go to RUN/eval-MODEL",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("few-shot", help="learn a new question from a few scenes on the frozen embedding")
    p.add_argument(
        "task",
        help="contains-COLOUR, contains-SHAPE, count-objects, any-stacked, count-stacked, or "
        "MODULE:NAME for a task of your own (a Task, or a function scene JSON -> label)",
    )
    p.add_argument("--classes", type=positive_int, default=2, help="labels of a MODULE:FUNCTION task (default 2)")
    p.add_argument("--save", type=path_arg, help="keep the learned head in this folder (activescene.load_head)")
    p.add_argument("--model", default="cpu-small", help="a bundled model (default cpu-small) or a run folder")
    p.add_argument(
        "--data", type=path_arg, default=Path("data/cpu-small"), help="dataset root (SPLIT/train, SPLIT/test)"
    )
    p.add_argument("--split", default="occluded", help="clear or occluded (default)")
    p.add_argument("--train-scenes", type=positive_int, default=200)
    p.add_argument("--test-scenes", type=positive_int, default=100)
    p.add_argument("--steps", type=positive_int, default=3000, help="updates of the new head (the thesis: 3,000)")
    p.add_argument(
        "--head",
        default="slots",
        help="slots (default: a linear layer on what enumerate lists), "
        "program (a one-line program over the listing, picked: for few labels) or cells (the decoded map, "
        "or the vector embedding); docs/query.md",
    )
    p.add_argument(
        "--draws",
        type=positive_int,
        help="disjoint sets of --train-scenes labelled scenes to learn from, "
        "for the spread a figure from few labels has (default 5 for program, 1 otherwise)",
    )
    p.add_argument(
        "--test-part",
        default="test",
        help="the part scored: test (default) or val, where heads and settings are chosen",
    )
    p.add_argument(
        "--baseline-steps",
        type=count_int,
        default=0,
        help="also train a fresh encoder and the head from raw frames for this many updates",
    )
    p.add_argument("--seed", type=count_int, default=0)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--out", type=path_arg, help="write TASK.json and TASK.md here")
    p.set_defaults(func=cmd_few_shot)


def cmd_train(args: argparse.Namespace) -> int:
    from activescene.train.checkpoint import read_config
    from activescene.train.config import load_run_config
    from activescene.train.loop import train

    if args.resume:
        if args.config or args.overrides:
            raise ActivesceneError("--resume continues a run with its own config.json; drop --config and overrides")
        config, run = read_config(args.resume), args.resume
    else:
        config = load_run_config(args.config, args.overrides)
        run = args.out
        inputs = [*config.train.train_data, *config.train.val_data]
        refuse_inside_inputs(run, data=inputs, models=[config.train.init_from] if config.train.init_from else [])
    if args.print_config:
        from activescene.config import describe

        print("\n".join(describe(config)))
        return 0
    last = train(config, run, resume=bool(args.resume), progress=not args.quiet, stop_at=args.stop_at).metrics
    if last:
        print(f"step {last.get('step')}: loss {last.get('loss', float('nan')):.4f}; run folder {run}")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from activescene.evaluate.report import evaluate_run, markdown_tables, write_report
    from activescene.locks import make_folder

    if args.out:  # before the evaluation: a bad --out fails at once, not after it
        make_folder(args.out, create=False)
        refuse_inside_inputs(args.out, data=(args.data, args.against), models=args.runs)
    if args.combine:
        if args.out is None:
            raise ConfigError("--combine writes the joined tables to --out DIR; name it")
        from activescene.evaluate.combine import combine_runs

        metrics, tables = combine_runs(args.runs, args.out)
        print(tables.read_text())
        print(f"wrote {metrics} and {tables}")
        return 0
    if args.data is None:
        raise ConfigError("--data: name the dataset root or the part to evaluate on")
    if args.part is not None and (Path(args.data) / "manifest.json").exists():
        raise ConfigError(
            f"--part {args.part}: {args.data} is one part already (--part picks SPLIT/PART under a "
            "dataset root); drop --part or name the root"
        )
    args.part = args.part or "test"
    if args.against is not None:
        if args.paired:
            raise ConfigError("--against compares one model on two renderings, --paired two models on one: pick one")
        from activescene.data.shards import atomic_write_text
        from activescene.evaluate.combine import paired_table, rendering_rows

        tables, record = [], []
        for run in args.runs:
            rows = rendering_rows(run, args.data, args.against, args.max_scenes, args.bootstrap, args.seed, args.device)
            tables.append(paired_table(f"{run} on {args.data}", f"on {args.against}", "the same scenes", rows))
            record.append({"run": str(run), "data": str(args.data), "against": str(args.against), "rows": rows})
        print("\n\n".join(tables))
        if args.out:
            folder = make_folder(args.out)
            atomic_write_text(folder / "renderings.md", "\n\n".join(tables) + "\n")
            atomic_write_text(folder / "renderings.json", json.dumps(record, indent=1) + "\n")
            print(f"wrote {folder / 'renderings.md'} and {folder / 'renderings.json'}")
        return 0
    if args.paired:
        if len(args.runs) != 2:
            raise ConfigError(f"--paired compares two runs, A and B; got {len(args.runs)}")
        from activescene.data.shards import atomic_write_text
        from activescene.evaluate.combine import paired_rows, paired_table

        rows = paired_rows(*args.runs, args.data, args.max_scenes, args.bootstrap, args.seed, args.device)
        table = paired_table(*args.runs, args.data, rows)
        print(table)
        if args.out:
            folder = make_folder(args.out)
            record = {"a": str(args.runs[0]), "b": str(args.runs[1]), "data": str(args.data), "rows": rows}
            atomic_write_text(folder / "paired.md", table + "\n")
            atomic_write_text(folder / "paired.json", json.dumps(record, indent=1) + "\n")
            print(f"wrote {folder / 'paired.md'} and {folder / 'paired.json'}")
        return 0
    results = []
    sensor = None if args.sensor_noise == "none" else args.sensor_noise
    for run in args.runs:  # each run folder's own tables go to RUN/eval: never through a link planted there
        own = Path(run) / ("eval" if sensor is None else f"eval-{sensor}")
        if Path(run).is_dir() and own.is_symlink():
            raise ConfigError(
                f"{own}: is a symbolic link; evaluate writes a run's own tables there and does not "
                "follow links it did not make: remove it (or pass --out DIR for the tables)"
            )
    for run in args.runs:
        result = evaluate_run(
            run,
            args.data,
            args.batch_size,
            args.bootstrap,
            args.seed,
            args.workers,
            args.device,
            args.max_scenes,
            args.part,
            args.allow_incomplete,
            progress=not args.quiet,
            sensor=sensor,
        )
        if Path(run).is_dir():  # a run or model folder of the user's; a bundled name's tables go to --out only
            write_report([result], Path(run) / ("eval" if sensor is None else f"eval-{sensor}"))
        results.append(result)
    if args.out:
        metrics, tables = write_report(results, args.out)
        print(f"wrote {metrics} and {tables}")
    print(markdown_tables(results))
    return 0


def cmd_few_shot(args: argparse.Namespace) -> int:
    from activescene.fewshot import few_shot, from_scratch, markdown_rows, task_from_spec
    from activescene.query import load_model

    if args.split not in SPLITS:
        raise ConfigError(f"--split: expected one of {SPLITS}, got {args.split!r}")
    if args.test_part not in ("test", "val"):
        raise ConfigError(f"--test-part: expected test or val, got {args.test_part!r}")
    task = task_from_spec(args.task, args.classes)
    if not Path(args.data).is_dir():
        raise ConfigError(
            f"--data {args.data}: no such folder (the root of the dataset the scenes come from, default "
            "data/cpu-small; on the quick start's data: --data data/smoke --model runs/smoke)"
        )
    from activescene.locks import make_folder

    reads = {"data": (args.data,), "models": (args.model,) if Path(args.model).is_dir() else ()}
    if args.save:
        from activescene.fewshot import check_head_folder

        check_head_folder(args.save)  # before the work
        make_folder(args.save, create=False, what="--save")
        refuse_inside_inputs(args.save, "--save", **reads)
    if args.out:
        make_folder(args.out, create=False, what="--out")
        refuse_inside_inputs(args.out, **reads)
    model = load_model(args.model).network
    train = Path(args.data) / args.split / "train"
    test = Path(args.data) / args.split / args.test_part
    head = few_shot(
        model,
        task,
        train,
        test,
        args.train_scenes,
        args.test_scenes,
        args.steps,
        seed=args.seed,
        head=args.head,
        progress=not args.quiet,
        draws=args.draws,
    )
    results = [head.result]
    if "warning" in head.result:
        print(f"note: {head.result['warning']}", file=sys.stderr)
    if "draws_note" in head.result:
        print(f"note: {head.result['draws_note']}", file=sys.stderr)
    if args.save:
        print(f"saved the head in {head.save(args.save)} (activescene.load_head)")
    if args.baseline_steps:
        results.append(
            from_scratch(
                load_model(args.model).network,
                task,
                train,
                test,
                args.train_scenes,
                args.test_scenes,
                args.baseline_steps,
                seed=args.seed,
                head=args.head,
                progress=not args.quiet,
            )
        )
    table = markdown_rows(results)
    print(table)
    if args.out:
        import json

        from activescene.data.shards import atomic_write_text
        from activescene.locks import make_folder

        out = make_folder(args.out)
        atomic_write_text(
            out / f"{task.name}.json", json.dumps({"model": args.model, "results": results}, indent=1) + "\n"
        )
        atomic_write_text(out / f"{task.name}.md", table + "\n")
        print(f"wrote {out / (task.name + '.json')} and {out / (task.name + '.md')}")
    return 0
