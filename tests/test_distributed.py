"""Data-parallel training on the CPU with the gloo backend: two processes under torchrun."""

from __future__ import annotations

import os
import socket
import subprocess
import sys

import numpy as np
import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from wmimic.ppo import Normalizer
from wmimic.checkpoint import load_checkpoint


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _merge_worker(rank, world, port, data, queue):
    os.environ.update(RANK=str(rank), WORLD_SIZE=str(world), LOCAL_RANK=str(rank), MASTER_ADDR="127.0.0.1",
                      MASTER_PORT=str(port))
    from wmimic.distributed import Distributed

    group = Distributed("cpu")
    norm = Normalizer(3)
    norm.update(torch.tensor(data[-1]))  # some history, the same on both ranks
    group.merge_normalizer(norm, torch.tensor(data[rank]))
    model = torch.nn.Linear(3, 2)
    torch.manual_seed(rank)  # different initial parameters on each rank
    torch.nn.init.normal_(model.weight)
    group.broadcast_parameters(model)
    group.check_identical(model, 0)
    differs = False
    with torch.no_grad():
        model.weight[0, 0] += rank
    try:
        group.check_identical(model, 7)
    except RuntimeError as e:
        differs = "iteration 7: parameters differ" in str(e)
    queue.put((rank, norm.mean.numpy(), norm.var.numpy(), float(norm.count), differs))
    group.close()


@pytest.mark.slow
def test_merged_normalizer_equals_all_data():
    rng = np.random.default_rng(0)
    data = [rng.normal(size=(40, 3)) * [1, 2, 3], rng.normal(size=(25, 3)) + 5, rng.normal(size=(10, 3))]
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    port = _free_port()
    procs = [ctx.Process(target=_merge_worker, args=(r, 2, port, data, queue)) for r in range(2)]
    for p in procs:
        p.start()
    results = sorted(queue.get(timeout=120) for _ in procs)
    for p in procs:
        p.join(timeout=60)
    ref = Normalizer(3)
    ref.update(torch.tensor(data[2]))
    ref.update(torch.tensor(np.concatenate(data[:2])))
    for rank, mean, var, count, differs in results:
        np.testing.assert_allclose(mean, ref.mean.numpy(), rtol=1e-10)
        np.testing.assert_allclose(var, ref.var.numpy(), rtol=1e-9)
        assert count == 75
        assert differs, "a parameter difference between ranks must be caught"


@pytest.mark.slow
def test_torchrun_two_processes_train_and_resume(tmp_path):
    out = tmp_path / "ddp"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    base = [sys.executable, "-m", "wmimic", "train", "--device", "cpu", "--num-envs", "2", "--out", str(out),
            "--no-progress", "--time-limit", "0.5"]
    r = subprocess.run(base + ["--iterations", "2", "--nproc", "2"], env=env, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    assert "torch.distributed.run" in r.stdout
    ckpt = load_checkpoint(out / "last.pt")
    assert ckpt["iteration"] == 2 and ckpt["env_steps"] == 2 * 2 * 2 * 16
    assert (out / "env_state.rank0.pt").is_file() and (out / "env_state.rank1.pt").is_file()
    r = subprocess.run(base + ["--iterations", "3", "--nproc", "2", "--resume"], env=env, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    assert load_checkpoint(out / "last.pt")["iteration"] == 3
    rows = (out / "metrics.csv").read_text().splitlines()
    assert len(rows) == 4, "rank 0 alone writes one row per iteration"
    assert not dist.is_initialized()
