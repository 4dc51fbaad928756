"""Data-parallel PPO with torch.distributed: one process per GPU (or CPU process), launched by torchrun.

Each rank simulates its own worlds on its own device (``cuda:LOCAL_RANK``, or the CPU with the gloo backend).
Parameters start equal (broadcast from rank 0), gradients are averaged with all-reduce after every backward pass,
and the observation normalizer merges the statistics of every rank's rollout (exact pooled mean and variance), so
every rank takes the same update and parameters stay identical (checked after each iteration). Rank 0 alone writes
logs and checkpoints; each rank saves its environment state beside them for ``--resume``.
"""

from __future__ import annotations

import os
import subprocess
import sys

import torch
import torch.distributed as dist

NCCL_ENV = {"NCCL_NVLS_ENABLE": "0", "TORCH_SYMM_MEM_DISABLE_MULTICAST": "1"}
"""Launch environment: NVLink multicast off."""


def launched() -> bool:
    """True inside a torchrun launch with more than one process."""
    return int(os.environ.get("WORLD_SIZE", "1")) > 1


def launch_torchrun(nproc: int, argv: list[str]) -> int:
    """Re-runs the ``wmimic`` command line ``argv`` (a ``train`` command, ``--nproc`` dropped) under torchrun with
    ``nproc`` processes, NVLink multicast off (:data:`NCCL_ENV`), and waits for it.

    Returns:
      torchrun's exit status.
    """
    rest = []
    skip = False
    for a in argv:
        if skip:
            skip = False
            continue
        if a == "--nproc":
            skip = True
            continue
        if a.startswith("--nproc="):
            continue
        rest.append(a)
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc-per-node={nproc}", "-m", "wmimic",
           *rest]
    print("wmimic train: " + " ".join(cmd))
    return subprocess.call(cmd, env={**os.environ, **NCCL_ENV})


class Distributed:
    """The process group of a torchrun launch."""

    def __init__(self, device: str):
        for k, v in NCCL_ENV.items():
            os.environ.setdefault(k, v)
        self.rank = int(os.environ["RANK"])
        self.world_size = int(os.environ["WORLD_SIZE"])
        self.local_rank = int(os.environ.get("LOCAL_RANK", self.rank))
        self.cuda = device.startswith("cuda")
        self.device = f"cuda:{self.local_rank}" if self.cuda else "cpu"
        if not dist.is_initialized():
            dist.init_process_group(backend="nccl" if self.cuda else "gloo")
        if self.cuda:
            torch.cuda.set_device(self.local_rank)

    def _tensors(self, model: torch.nn.Module):
        return [p.data for p in model.parameters()] + [b for b in model.buffers()]

    def broadcast_parameters(self, model: torch.nn.Module):
        """Every rank starts from rank 0's parameters and buffers."""
        for t in self._tensors(model):
            dist.broadcast(t, src=0)

    def average_gradients(self, model: torch.nn.Module):
        """All-reduce (mean) of every gradient, one flat buffer."""
        grads = [p.grad for p in model.parameters() if p.grad is not None]
        if not grads:
            return
        flat = torch.cat([g.reshape(-1) for g in grads])
        dist.all_reduce(flat, op=dist.ReduceOp.SUM)
        flat /= self.world_size
        offset = 0
        for g in grads:
            n = g.numel()
            g.copy_(flat[offset:offset + n].view_as(g))
            offset += n

    def mean(self, t: torch.Tensor) -> torch.Tensor:
        """The mean of ``t`` over ranks."""
        t = t.clone()
        dist.all_reduce(t, op=dist.ReduceOp.SUM)
        return t / self.world_size

    def merge_normalizer(self, normalizer, obs: torch.Tensor):
        """Merges the pooled statistics of every rank's ``obs`` (..., dim) into ``normalizer``: count, sum and sum
        of squares all-reduced in float64, so the result equals one update on all ranks' data."""
        x = obs.reshape(-1, obs.shape[-1]).to(torch.float64)
        stats = torch.cat([torch.tensor([float(x.shape[0])], dtype=torch.float64, device=x.device), x.sum(0),
                           (x * x).sum(0)])
        dist.all_reduce(stats, op=dist.ReduceOp.SUM)
        n = stats[0]
        dim = x.shape[1]
        mean = stats[1:1 + dim] / n
        var = torch.clamp(stats[1 + dim:] / n - mean * mean, min=0.0)
        normalizer.merge(mean.to(normalizer.mean.device), var.to(normalizer.mean.device), float(n))

    def check_identical(self, model: torch.nn.Module, iteration: int):
        """Raises when a rank's parameters differ from rank 0's."""
        flat = torch.cat([t.reshape(-1).to(torch.float64) for t in self._tensors(model)])
        ref = flat.clone()
        dist.broadcast(ref, src=0)
        diff = (flat - ref).abs().max().reshape(1)
        dist.all_reduce(diff, op=dist.ReduceOp.MAX)
        if float(diff) != 0.0:
            raise RuntimeError(f"iteration {iteration}: parameters differ across ranks by {float(diff):.3e}")

    def broadcast(self, t: torch.Tensor):
        """Rank 0's ``t`` on every rank, in place."""
        dist.broadcast(t, src=0)

    def barrier(self):
        dist.barrier()

    def close(self):
        if dist.is_initialized():
            dist.destroy_process_group()
