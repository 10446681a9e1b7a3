"""DistributedDataParallel when launched by torchrun (WORLD_SIZE > 1); a no-op on a single device."""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch import nn

from ..errors import DiffproxyError


@dataclass(frozen=True)
class Distributed:
    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def active(self) -> bool:
        return self.world > 1


def setup(device: str) -> tuple[Distributed, torch.device]:
    """Read torchrun's environment, join the process group and pick this rank's device."""
    if device == "cuda" and not torch.cuda.is_available():
        raise DiffproxyError("--device cuda was asked for, but CUDA is not available here")
    if device not in ("cpu", "cuda"):
        raise DiffproxyError(f"--device must be cpu or cuda, got '{device}'")
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return Distributed(), torch.device(device)
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    if not dist.is_initialized():
        dist.init_process_group("nccl" if device == "cuda" else "gloo")
    if device == "cuda":
        torch.cuda.set_device(local_rank)
        return Distributed(dist.get_rank(), world, local_rank), torch.device("cuda", local_rank)
    return Distributed(dist.get_rank(), world, local_rank), torch.device("cpu")


def wrap(module: nn.Module, ctx: Distributed, device: torch.device) -> nn.Module:
    """The module itself, or a DDP wrapper that averages its gradients over ranks."""
    if not ctx.active:
        return module
    ids = [device.index] if device.type == "cuda" else None
    return nn.parallel.DistributedDataParallel(module, device_ids=ids)


def all_true(flag: bool, ctx: Distributed, device: torch.device) -> bool:
    """True when `flag` holds on every rank (so all ranks stop together)."""
    if not ctx.active:
        return flag
    t = torch.tensor([1.0 if flag else 0.0], device=device)
    dist.all_reduce(t, op=dist.ReduceOp.MIN)
    return bool(t.item() > 0.5)


def barrier(ctx: Distributed) -> None:
    if ctx.active:
        dist.barrier()
