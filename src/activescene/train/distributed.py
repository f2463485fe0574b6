"""torch.distributed helpers: one code path for one process, one GPU and ``torchrun``.

``torchrun`` sets RANK, WORLD_SIZE and LOCAL_RANK; without them the run is a
single process. Gloo on the CPU, NCCL on GPUs. Only rank 0 writes files.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist

from activescene.devices import resolve_device
from activescene.errors import ConfigError


@dataclass(frozen=True)
class Context:
    rank: int
    world_size: int
    local_rank: int
    device: torch.device

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1


def setup(device: str = "auto") -> Context:
    rank = int(os.environ.get("RANK", 0))
    world = int(os.environ.get("WORLD_SIZE", 1))
    local = int(os.environ.get("LOCAL_RANK", 0))
    dev = resolve_device(device, "train.device")  # malformed or absent: one line, before anything is written
    use_cuda = dev.type == "cuda"
    if world > 1 and dev.index is not None and use_cuda:
        raise ConfigError(
            f"train.device: {device}, but torchrun gives each of its {world} processes its own GPU "
            "(LOCAL_RANK); use cuda or auto"
        )
    if world > 1 and dev.type == "mps":  # gloo cannot reduce MPS tensors
        if device != "auto":
            raise ConfigError(f"train.device: {device}, but mps trains in one process only; use cpu under torchrun")
        dev = torch.device("cpu")
    if use_cuda and (world > 1 or dev.index is None):
        dev = torch.device(f"cuda:{local}")
    if use_cuda:
        torch.cuda.set_device(dev)
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if use_cuda else "gloo")
    return Context(rank, world, local, dev)


def barrier(ctx: Context) -> None:
    if ctx.distributed:
        dist.barrier()


def teardown(ctx: Context) -> None:
    if ctx.distributed and dist.is_initialized():
        dist.destroy_process_group()
