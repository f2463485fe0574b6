"""Command-line front: ``activescene generate | generate-suite | verify | show | train | evaluate |
evaluate-active | gate | train-greedy | search-plan | demo | few-shot | calibrate | convert | bundle``.

Holds no logic beyond turning arguments into configs and calls. Each job's verbs are a module of their own
(``data``, ``models``, ``release``, ``active``; their shared argument types in ``args``); this one builds the
parser from them and runs a verb with the project's one-line errors.
"""

from __future__ import annotations

import argparse
import errno
import sys

from activescene.cli import active, data, models, release
from activescene.errors import ActivesceneError
from activescene.version import __version__


class _Parser(argparse.ArgumentParser):
    """argparse with the project's one-line errors: ``activescene VERB: error: ...`` and where to look, without
    the usage block (``--help`` still prints it)."""

    def error(self, message: str):  # noqa: D102 - argparse's hook
        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="activescene",
        description="Active scene understanding: RGB-D scene datasets, networks, training, evaluation.",
    )
    parser.add_argument("--version", action="version", version=f"activescene {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for verbs in (data, models, release, active):
        verbs.add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        args, extra = build_parser().parse_known_args(argv)
    except SystemExit as exc:  # argparse: --help, --version, or a bad argument (its one error line printed)
        return exc.code if isinstance(exc.code, int) else 2
    if extra and args.command == "train":  # key=value overrides on both sides of an option are still overrides
        args.overrides = [*args.overrides, *(e for e in extra if "=" in e and not e.startswith("-"))]
        extra = [e for e in extra if not ("=" in e and not e.startswith("-"))]
    if extra:
        print(
            f"activescene {args.command}: error: unrecognized arguments: {' '.join(extra)} "
            f"(see activescene {args.command} --help)",
            file=sys.stderr,
        )
        return 2
    try:
        return args.func(args)
    except ActivesceneError as exc:  # the project's own input errors; anything else is a bug: its traceback shows
        print(f"activescene {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"activescene {args.command}: interrupted; rerun the same command to resume", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the output piped into a reader that stopped (| head): no traceback, nothing lost
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # Python's own flush at exit is quiet
        return 141
    except OSError as exc:  # the disk, not the input: one line, and what the user can do about it
        reason = WRITE_FAULTS.get(exc.errno)
        if reason is None:
            raise
        where = f" writing {exc.filename}" if exc.filename else ""
        print(
            f"activescene {args.command}: error: {reason}{where}; every file finished before it is kept "
            "(each is written whole, then renamed), so fix that and rerun the same command to resume",
            file=sys.stderr,
        )
        return 2


WRITE_FAULTS = {
    errno.ENOSPC: "disk full",
    errno.EDQUOT: "disk quota exceeded",
    errno.EROFS: "read-only file system",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
}
"""OS errors that mean "cannot write here", turned into one line by ``main``."""
