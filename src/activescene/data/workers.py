"""Rendering worker processes fed over plain pipes.

``RenderWorkers(job, n).imap(indices)`` yields each scene's ``(key, files)`` in
the order of ``indices``, rendered by ``n`` fresh Python processes (each with
its own GL context: nothing is forked from a process that may hold one).

Why not ``multiprocessing.Pool``: its queues are guarded by named POSIX
semaphores in ``/dev/shm``, and a kill -9 of the whole process group (a
scheduler cancelling a job) leaves them behind, six per run (measured). Pipes
are plain file descriptors that the kernel closes with their process, so
nothing can leak; the protocol is pickles, length-prefixed, on a pair of
pipes per worker. Each worker holds two scenes in flight, so it never waits
for the parent.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import struct
import subprocess
import sys
from collections.abc import Iterator
from typing import Any, BinaryIO

IN_FLIGHT = 2
"""Scenes sent ahead to each worker."""


def send_message(stream: BinaryIO, obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(struct.pack("<Q", len(data)) + data)
    stream.flush()


def receive_message(stream: BinaryIO) -> Any:
    head = stream.read(8)
    if len(head) < 8:
        raise EOFError("the other end of the pipe closed")
    (size,) = struct.unpack("<Q", head)
    data = stream.read(size)
    if len(data) < size:
        raise EOFError("the other end of the pipe closed mid-message")
    return pickle.loads(data)


class RenderWorkers:
    """``workers`` processes that render scenes of ``job`` (a ``data.manifest.Job``), ``threads`` each."""

    def __init__(self, job, workers: int, threads: int | None = 1) -> None:
        self.procs: list[subprocess.Popen] = []
        self.inputs: list[BinaryIO] = []
        self.outputs: list[BinaryIO] = []
        try:
            for _ in range(workers):
                to_child, from_parent = os.pipe()
                to_parent, from_child = os.pipe()
                proc = subprocess.Popen(
                    [sys.executable, "-m", "activescene.data.render_worker", str(to_child), str(from_child)],
                    pass_fds=(to_child, from_child),
                    stdin=subprocess.DEVNULL,
                )
                os.close(to_child)
                os.close(from_child)
                self.procs.append(proc)
                self.inputs.append(os.fdopen(from_parent, "wb"))
                self.outputs.append(os.fdopen(to_parent, "rb"))
                send_message(self.inputs[-1], (job, threads))
        except BaseException:
            self.close()
            raise

    def imap(self, indices: list[int]) -> Iterator[tuple[str, dict[str, bytes]]]:
        n = len(self.procs)
        for k, index in enumerate(indices[: IN_FLIGHT * n]):  # scene k goes to worker k % n
            send_message(self.inputs[k % n], index)
        for k, _ in enumerate(indices):
            worker = k % n
            try:
                status, value = receive_message(self.outputs[worker])
            except EOFError:
                code = self.procs[worker].poll()
                raise RuntimeError(f"rendering worker {self.procs[worker].pid} died (exit code {code})") from None
            if status == "error":
                raise value
            ahead = k + IN_FLIGHT * n
            if ahead < len(indices):
                send_message(self.inputs[worker], indices[ahead])
            yield value

    def close(self) -> None:
        for stream in (*self.inputs, *self.outputs):
            with contextlib.suppress(OSError):
                stream.close()
        for proc in self.procs:
            proc.terminate()
        for proc in self.procs:
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
