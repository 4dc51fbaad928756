"""Checkpoints: atomic writes, reading with clear errors, shipped policies and policy exports.

A run's checkpoint (``last.pt``, ``best.pt``; kind ``run``) holds the policy with its observation normalizer, the
optimizer, every random generator, the iteration count, the environment's state and the run's configuration, so
``--resume`` continues exactly. A policy export (kind ``policy``, ``wmimic export``) keeps only what playing a
policy needs: the actor, its observation normalizer and the configuration. wmimic ships exports in ``policies/``,
which ``--checkpoint NAME`` names.
"""

from __future__ import annotations

import importlib.resources
import os
import pathlib

import numpy as np
import torch

CHECKPOINT_FORMAT = "wmimic.checkpoint"
CHECKPOINT_VERSION = 2
"""Version 2 adds the termination settings and the observation to the configuration; version 1 files (before
them) still play and evaluate, with DeepMimic's observation, but do not resume."""
KIND_RUN, KIND_POLICY = "run", "policy"
"""Checkpoint kinds: a run's ``last.pt`` / ``best.pt`` (everything, resumable) or a policy export (actor and
normalizer only)."""


class TrainingError(RuntimeError):
    """Training stopped: a NaN, or a checkpoint that cannot be used."""


_ARRAY_GLOBALS = [np._core.multiarray._reconstruct, np.ndarray, np.dtype] + sorted(
    {type(np.dtype(t)) for t in (np.bool_, np.uint8, np.int32, np.int64, np.uint32, np.uint64, np.float32, np.float64)},
    key=lambda t: t.__name__)
"""What a checkpoint may hold besides tensors and plain Python values: numpy arrays (random generators' states,
the environment's clocks) of numeric dtypes. Nothing else is unpickled."""


def read_data(path: str | os.PathLike):
    """Returns the contents of a file written by :func:`atomic_save`, read as data: tensors, numpy arrays of
    numeric dtypes and plain Python values only (``torch.load`` with ``weights_only``), so that a shared file
    cannot run code.

    Raises:
      TrainingError: naming the file, when it holds anything else or is not a torch file.
    """
    try:
        with torch.serialization.safe_globals(_ARRAY_GLOBALS):
            return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:
        reason = str(e).splitlines()[0] if str(e) else type(e).__name__
        if "Weights only load failed" in reason:
            try:
                found = [g for g in torch.serialization.get_unsafe_globals_in_checkpoint(path)
                         if g not in {f"{x.__module__}.{x.__qualname__}" for x in _ARRAY_GLOBALS}]
            except Exception:  # not a torch zip file at all: some torch versions say so only here
                found = []
            if found:
                reason = (f"it holds Python objects other than tensors, arrays and plain values ({', '.join(found)}), "
                          "which wmimic does not unpickle: a checkpoint is read as data and never runs code")
            else:
                reason = "it is not a file written by torch.save"
        raise TrainingError(f"checkpoint {path}: cannot be read as a wmimic checkpoint: {reason}") from e


def atomic_save(obj, path: pathlib.Path):
    """torch.save to a temporary file beside ``path``, then rename over it: a reader never sees half a file, and an
    interrupted save leaves the previous file as it was."""
    path = pathlib.Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        torch.save(obj, tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def shipped_policies() -> list[str]:
    """Returns the names of the policies shipped in ``policies/``, sorted."""
    return sorted(p.name[:-3] for p in importlib.resources.files("wmimic.policies").iterdir() if p.name.endswith(".pt"))


def checkpoint_path(path_or_name: str | os.PathLike) -> pathlib.Path:
    """Returns the path of a checkpoint file, or of a shipped policy given by name (``walk``); raises
    FileNotFoundError for neither."""
    s = os.fspath(path_or_name)
    if os.path.exists(s) or os.sep in s or s.endswith(".pt"):
        return pathlib.Path(s)
    if s in shipped_policies():
        return pathlib.Path(str(importlib.resources.files("wmimic.policies") / f"{s}.pt"))
    raise FileNotFoundError(f"checkpoint {s}: no such file, and not a shipped policy (those are {shipped_policies()})")


def load_checkpoint(path: str | os.PathLike, resumable: bool = False) -> dict:
    """Reads a checkpoint (a file or a shipped policy's name) and returns its dict, with errors that name the file
    and what was expected; ``resumable`` refuses a policy export and a file of an earlier version."""
    path = checkpoint_path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path}: no such file")
    ckpt = read_data(path)
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise TrainingError(f"checkpoint {path}: not a wmimic checkpoint (field 'format' != {CHECKPOINT_FORMAT!r})")
    version = ckpt.get("version")
    readable = (1, CHECKPOINT_VERSION) if not resumable else (CHECKPOINT_VERSION,)
    if version not in readable:
        raise TrainingError(f"checkpoint {path}: version {version}, expected {' or '.join(map(str, readable))}"
                            + (" to resume (earlier versions play and evaluate only)" if resumable else ""))
    if resumable and ckpt.get("kind", KIND_RUN) != KIND_RUN:
        raise TrainingError(f"checkpoint {path}: a policy export (field 'kind' is {ckpt['kind']!r}: actor and "
                            f"normalizer only), which plays and evaluates but cannot resume training")
    return ckpt


def export_policy(checkpoint: str | os.PathLike, out: str | os.PathLike) -> dict:
    """Writes the policy of a run's checkpoint alone (actor, log-std and observation normalizer, on the CPU, with
    the run's configuration), for ``play`` and ``eval``. Returns what was written: ``path``, ``iteration``,
    ``env_steps`` and the file's size in ``bytes``."""
    ckpt = load_checkpoint(checkpoint, resumable=True)
    keep = {k: v.cpu() for k, v in ckpt["model"].items() if not k.startswith("critic.")}
    doc = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "kind": KIND_POLICY, "model": keep,
           **{k: ckpt[k] for k in ("iteration", "env_steps", "config", "obs_dim", "action_dim", "character")},
           "source": f"exported from {os.fspath(checkpoint)} (iteration {ckpt['iteration']})"}
    if "eval" in ckpt:
        doc["eval"] = ckpt["eval"]
    out = pathlib.Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_save(doc, out)
    return {"path": str(out), "iteration": ckpt["iteration"], "env_steps": ckpt["env_steps"],
            "bytes": out.stat().st_size}


def check_compatible(ckpt: dict, env, path, same_clips: bool = False):
    """Raises TrainingError when the checkpoint's policy does not fit ``env`` (observation, action, character);
    with ``same_clips`` (a resume) also when ``env``'s clips are not the ones it was trained on (names and frames,
    :func:`wmimic.motion.clip_hashes`; checkpoints before the library have no record and are not checked)."""
    for key, ours in (("obs_dim", env.obs_dim), ("action_dim", env.action_dim), ("character", env.m.body_names)):
        if ckpt[key] != ours:
            raise TrainingError(f"checkpoint {path}: {key} {ckpt[key]!r} does not match this environment's {ours!r}")
    if same_clips and "clips" in ckpt:
        from wmimic.motion import clip_hashes

        ours = clip_hashes(env.clips)
        if [list(c) for c in ckpt["clips"]] != ours:
            theirs = [c[0] for c in ckpt["clips"]]
            changed = [n for (n, h), (n2, h2) in zip(ckpt["clips"], ours) if n == n2 and h != h2]
            raise TrainingError(f"checkpoint {path}: trained on the clips {theirs}; --motion "
                                f"{env.cfg.motion} now gives {[c[0] for c in ours]}"
                                + (f" (other frames under the names {changed})" if changed else ""))
