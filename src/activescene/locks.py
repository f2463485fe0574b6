"""One writer per output folder: an advisory ``fcntl`` lock on ``FOLDER/.lock``.

Every command that writes a dataset part or a run folder holds the lock of that
folder while it writes. A second writer is refused at once with an error that
names the holder (host, process id, command and start time, which the holder
writes into the lock file). The kernel drops the lock when its process dies,
kill -9 included, so a stale lock file never blocks a rerun.

Fan-out jobs of one dataset part (``generate --shards I/N`` on a shared folder)
take the lock shared, so they can run side by side on disjoint shards, while a
plain run (which writes every shard) takes it exclusively; the check-or-create
of the part's manifest happens under a short exclusive lock, so two jobs with
different arguments cannot both start. ``flock`` is local to a machine on some
network file systems: across machines, fan-out relies on the jobs' disjoint
shards and on the manifest check.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from activescene.errors import ActivesceneError, ConfigError

LOCK_NAME = ".lock"


class FolderBusyError(ActivesceneError):
    """Another process is writing into the folder."""


def refuse_folders(paths, what: str = "--out") -> None:
    """A ``ConfigError`` naming the first of ``paths`` (files a command is about to write) that is a folder, so a
    report is refused before any of its files is rewritten, not half-written."""
    for path in paths:
        if Path(path).is_dir():
            raise ConfigError(f"{what} {path}: is a folder where a file is written; move it aside")


def make_folder(folder: Path | str, create: bool = True, what: str = "") -> Path:
    """``folder`` made with its parents; a file in the way is a ``ConfigError`` naming it (and ``what``, e.g.
    ``--out``). ``create=False`` only checks, before any work, that it could be made: nothing is in the way and
    its nearest existing folder takes a new folder (one is made there and removed again, so a read-only or
    special file system such as /proc is refused now, not after the work)."""
    folder = Path(folder)
    name = f"{what} {folder}" if what else str(folder)
    dangling = next((p for p in (folder, *folder.parents) if p.is_symlink() and not p.exists()), None)
    if dangling is not None:  # a link to nothing, or a loop of links: neither a file nor a folder to write into
        raise ConfigError(f"{name}: cannot make this folder, {dangling} is a link to nothing (or a loop of links)")
    if not create:
        blocker = next((p for p in (folder, *folder.parents) if p.exists() and not p.is_dir()), None)
        if blocker is not None:
            raise ConfigError(f"{name}: cannot make this folder, {blocker} is a file")
        base = next((p for p in (folder, *folder.parents) if p.is_dir()), Path("."))
        try:
            os.rmdir(tempfile.mkdtemp(prefix=".activescene-probe-", dir=base))
        except OSError as exc:
            doing = "cannot write into this folder" if base == folder else f"cannot make this folder in {base}"
            raise ConfigError(f"{name}: {doing} ({exc.strerror or exc})") from None
        return folder
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        blocker = next((p for p in (folder, *folder.parents) if p.exists() and not p.is_dir()), folder)
        raise ConfigError(f"{name}: cannot make this folder, {blocker} is a file") from None
    except OSError as exc:  # permission, a read-only or special file system (/proc), a name too long
        raise ConfigError(f"{name}: cannot make this folder ({exc.strerror or exc})") from None
    return folder


def _open_lock(path: Path):
    """The lock file at ``path``, opened for reading and appending (created if missing), never through a symbolic
    link: a link there is refused, so a lock cannot overwrite the file it points to."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_NOFOLLOW, 0o644)
    except OSError as exc:
        if path.is_symlink():
            raise ConfigError(
                f"{path}: is a symbolic link; a lock file is never written through one (remove it and rerun)"
            ) from None
        if isinstance(exc, IsADirectoryError):
            raise ConfigError(f"{path}: is a folder, where the writer's lock file goes; remove it and rerun") from None
        raise
    return os.fdopen(fd, "a+")


def _holder(handle) -> str:
    handle.seek(0)
    try:
        info = json.loads(handle.read() or "{}")
    except json.JSONDecodeError:
        return "another process"
    started = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(info.get("since", 0)))
    return f"process {info.get('pid')} on {info.get('host')} ({info.get('command', '?')!r}, since {started})"


@contextlib.contextmanager
def folder_lock(folder: Path | str, what: str, shared: bool = False) -> Iterator[None]:
    """Hold the writer's lock of ``folder`` (created if missing) for the ``with`` block.

    ``what`` names the folder in the error (e.g. "dataset part", "run folder"); ``shared`` lets other shared
    holders in (fan-out jobs) but no exclusive one. Raises ``FolderBusyError`` naming the holder.
    """
    created = not Path(folder).exists()
    folder = make_folder(folder)
    busy = f"{folder}: another writer holds this {what}: {{holder}}; wait for it or use another folder"
    try:
        with file_lock(folder / LOCK_NAME, busy, shared):
            yield
    finally:
        if created:
            _remove_if_empty(folder)


@contextlib.contextmanager
def file_lock(path: Path, busy: str, shared: bool = False) -> Iterator[None]:
    """Hold an ``fcntl`` lock on the file ``path`` (created if missing, never through a link) for the ``with``
    block; an exclusive holder writes who it is into it. Taken: ``FolderBusyError(busy)``, ``{holder}`` in
    ``busy`` replaced by the holder."""
    handle = _open_lock(path)  # held for the whole block
    try:
        try:
            fcntl.flock(handle, (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
        except BlockingIOError:
            raise FolderBusyError(busy.replace("{holder}", _holder(handle))) from None
        if not shared:
            handle.seek(0)
            handle.truncate()
            handle.write(
                json.dumps(
                    {
                        "pid": os.getpid(),
                        "host": socket.gethostname(),
                        "since": time.time(),
                        "command": " ".join(os.path.basename(a) for a in sys.argv[:3]),
                    }
                )
            )
            handle.flush()
        yield
    finally:
        handle.close()  # releases the lock


def _remove_if_empty(folder: Path) -> None:
    """Remove a folder this writer made if nothing but lock files is in it (the writer failed at once)."""
    locks = {LOCK_NAME, LOCK_NAME + ".manifest"}
    with contextlib.suppress(OSError):
        if set(os.listdir(folder)) <= locks:
            for name in locks:
                (folder / name).unlink(missing_ok=True)
            folder.rmdir()


@contextlib.contextmanager
def manifest_lock(folder: Path | str) -> Iterator[None]:
    """A short exclusive hold, waited for, around reading or writing a folder's manifest: fan-out jobs of one
    part take turns to check it against their arguments and to rebuild it from the sidecars."""
    folder = make_folder(folder)
    with _open_lock(folder / (LOCK_NAME + ".manifest")) as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        yield
