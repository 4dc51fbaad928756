"""CUDA binaries compiled ahead of time, on a machine without a GPU: the Warp kernel cache of a GPU machine filled
before it starts, so that it compiles nothing.

A Warp module's binary is found in the cache by the module's hash, which covers its kernels' code, its options and
the block size it is launched with. wmimic's per-size kernels (the tiled Cholesky and Newton kernels, one module per
character's dof count) exist only once a model of that size is built, so the modules to compile are found by running
the work itself on the CPU, briefly, and recording each launch's module and the block size CUDA would give it.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import os
import pathlib
import tempfile
import time

import warp as wp
import warp._src.context as _wp_context

CUDA_DEFAULT_BLOCK_DIM = 256
"""The block size of a CUDA launch that gives none (Warp's default)."""


@dataclasses.dataclass(frozen=True)
class Variant:
    """A module as a CUDA launch loads it."""

    module: _wp_context.Module
    block_dim: int

    @property
    def identifier(self) -> str:
        """The module's folder in the kernel cache: ``wp_<name>_<first 7 hex digits of the hash>``."""
        return self.module.get_module_identifier(block_dim=self.block_dim)

    def binary_name(self, arch: int) -> str:
        """The file name a CUDA device of compute capability ``arch`` loads (a cubin, as wmimic sets Warp to)."""
        return self.module._get_compile_output_name(None, output_arch=arch, use_ptx=False, block_dim=self.block_dim)

    def meta_name(self) -> str:
        return self.module._get_meta_name(block_dim=self.block_dim)


@contextlib.contextmanager
def recorded_launches():
    """Within the block, every ``wp.launch`` and ``wp.launch_tiled`` adds the :class:`Variant` a CUDA device would
    load for it to the yielded set (the launch itself goes on as usual, on whatever device it names)."""
    seen: set[Variant] = set()
    launch, launch_tiled = wp.launch, wp.launch_tiled

    def record(kernel, block_dim):
        cuda_block_dim = CUDA_DEFAULT_BLOCK_DIM if block_dim is None or block_dim <= 0 else int(block_dim)
        seen.add(Variant(kernel.module, cuda_block_dim))

    def recording_launch(kernel, *args, **kwargs):
        record(kernel, kwargs.get("block_dim"))
        return launch(kernel, *args, **kwargs)

    def recording_launch_tiled(kernel, *args, **kwargs):
        record(kernel, kwargs.get("block_dim"))
        return launch_tiled(kernel, *args, **kwargs)

    wp.launch, wp.launch_tiled = recording_launch, recording_launch_tiled
    try:
        yield seen
    finally:
        wp.launch, wp.launch_tiled = launch, launch_tiled


def run_workload(characters: tuple[str, ...] = ("humanoid", "humanoid_hinge"), tasks: tuple[str, ...] | None = None):
    """Runs on the CPU, for each character and task, what a GPU run launches: one PPO iteration of two worlds with
    Warp's physics and an evaluation (``wmimic train``, ``eval`` and ``play`` step the same environment), then
    ``forward`` and ``step`` of a bare Data (``bench/step.py``). Seconds per character once the CPU kernel cache
    is warm. ``tasks``: default every task of :data:`wmimic.tasks.TASKS`."""
    import wmimic
    from wmimic.config import TrainConfig
    from wmimic.env import EnvConfig
    from wmimic.motion import default_motion
    from wmimic.ppo import PPOConfig
    from wmimic.tasks import TASKS
    from wmimic.train import train

    with tempfile.TemporaryDirectory() as tmp:
        for character in characters:
            name = "" if character == "humanoid" else character
            for task in tasks if tasks is not None else tuple(TASKS):
                env = EnvConfig(motion=default_motion(character), character=name, num_envs=2, time_limit=0.2,
                                physics="warp", task=task)
                cfg = TrainConfig(env=env, ppo=PPOConfig(num_steps=2, num_minibatches=1, num_epochs=1, hidden=(8,)),
                                  iterations=1, eval_every=1, eval_envs=2, eval_seconds=0.1, device="cpu",
                                  out=str(pathlib.Path(tmp) / f"{character}-{task}"))
                train(cfg, progress=False)
            mjm = wmimic.load_mjcf(wmimic.character_file(name))
            m = wmimic.put_model(mjm, "cpu")
            d = wmimic.make_data(m, 2)
            wmimic.forward(m, d)
            wmimic.step(m, d)
    wp.synchronize()


def compile_variants(variants, arch: int, cache_dir: str | os.PathLike | None = None, workers: int | None = None):
    """Compiles each :class:`Variant` to a cubin for ``arch`` (90: H100, H200) with NVRTC, which needs no GPU,
    into ``cache_dir`` laid out as Warp's kernel cache (``<cache_dir>/<identifier>/``; default Warp's own kernel
    cache). Returns (variant, path of the binary, seconds spent compiling it, 0 where it was there already) per
    variant, sorted by module name."""
    root = pathlib.Path(cache_dir if cache_dir is not None else wp.config.kernel_cache_dir)

    def one(v: Variant):
        options = dict(v.module.resolve_options(wp.config, block_dim=v.block_dim))
        folder = root / v.identifier
        t0 = time.perf_counter()
        compiled = v.module._compile(None, folder, v.binary_name(arch), output_arch=arch, use_ptx=False,
                                     options=options)
        return v, folder / v.binary_name(arch), (time.perf_counter() - t0) if compiled else 0.0

    todo = sorted(variants, key=lambda v: (v.module.name, v.block_dim))
    for v in todo:  # hashing runs codegen of wp.static expressions: once per module, here, not in the threads
        v.module.get_module_hash(v.block_dim)
    with concurrent.futures.ThreadPoolExecutor(workers or os.cpu_count() or 1) as pool:
        return list(pool.map(one, todo))


def precompile(arch: int = 90, characters: tuple[str, ...] = ("humanoid", "humanoid_hinge"),
               cache_dir: str | os.PathLike | None = None) -> list[tuple[Variant, pathlib.Path, float]]:
    """Records the modules of :func:`run_workload` and compiles them for ``arch`` (:func:`compile_variants`);
    returns its list."""
    with recorded_launches() as variants:
        run_workload(characters)
    return compile_variants(variants, arch, cache_dir)
