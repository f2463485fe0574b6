"""The rendering worker's side of ``activescene.data.workers``: run as ``python -m
activescene.data.render_worker READ_FD WRITE_FD`` by ``RenderWorkers`` (a module of its own, which the package
does not import, so that running it does not import it twice)."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import sys

from activescene.data.workers import receive_message, send_message


def serve(read_fd: int, write_fd: int) -> None:
    """The worker's loop: one renderer for its whole life, one scene per message until the pipe closes."""
    from activescene.data.generate import scene_files
    from activescene.render.base import make_renderer

    inbox, outbox = os.fdopen(read_fd, "rb"), os.fdopen(write_fd, "wb")
    job, threads = receive_message(inbox)
    if threads:
        os.environ["LP_NUM_THREADS"] = str(threads)  # llvmpipe's rasteriser threads
    render = job.config.render
    if threads and render.backend == "blender" and render.blender_threads == 0:
        render = dataclasses.replace(render, blender_threads=threads)  # the same pixels, fewer threads each
    try:
        renderer, failure = make_renderer(render), None
    except Exception as exc:  # noqa: BLE001 - sent back and raised in the parent
        renderer, failure = None, exc
    while True:
        try:
            index = receive_message(inbox)
        except EOFError:
            break
        try:
            if failure is not None:
                raise failure
            result = ("ok", scene_files(job.config, job.base_seed, job.split, job.part, index, renderer))
        except Exception as exc:  # noqa: BLE001 - sent back and raised in the parent
            result = ("error", exc)
        try:
            send_message(outbox, result)
        except BrokenPipeError:
            break
    if renderer is not None:
        renderer.close()


if __name__ == "__main__":
    with contextlib.suppress(KeyboardInterrupt):  # the parent's Ctrl-C reaches the whole process group
        serve(int(sys.argv[1]), int(sys.argv[2]))
