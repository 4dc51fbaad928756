"""A thin Gymnasium vector-env adapter over :class:`wmimic.env.ImitationEnv` (needs the ``gymnasium`` package).

``reset`` and ``step`` follow ``gymnasium.vector.VectorEnv`` (autoreset "next step" semantics do not apply: finished
worlds restart within the same step, as the wrapped environment does): observations, rewards and flags are numpy
arrays (set ``as_torch=True`` to keep torch tensors on the device); ``terminated`` is a fall or the end of a clip
that does not loop, ``truncated`` a timeout, and ``info["final_obs"]`` holds the observations before restarts.
"""

from __future__ import annotations

import numpy as np
import torch

from wmimic.env import EnvConfig, ImitationEnv

try:
    import gymnasium as gym
    from gymnasium.vector import VectorEnv
except ImportError as e:  # pragma: no cover - depends on the installation
    raise ImportError("wmimic.gym needs gymnasium: pip install gymnasium") from e


class GymVectorEnv(VectorEnv):
    """``num_envs`` imitation worlds as a Gymnasium vector environment."""

    metadata = {"autoreset_mode": "same-step"}

    def __init__(self, cfg: EnvConfig, device: str | None = None, seed: int = 0, as_torch: bool = False):
        self.env = ImitationEnv(cfg, device=device, seed=seed)
        self.num_envs = cfg.num_envs
        self.as_torch = as_torch
        inf = np.float32(np.inf)
        self.single_observation_space = gym.spaces.Box(-inf, inf, (self.env.obs_dim,), np.float32)
        self.single_action_space = gym.spaces.Box(-inf, inf, (self.env.action_dim,), np.float32)
        self.observation_space = gym.spaces.Box(-inf, inf, (self.num_envs, self.env.obs_dim), np.float32)
        self.action_space = gym.spaces.Box(-inf, inf, (self.num_envs, self.env.action_dim), np.float32)

    def _out(self, x):
        return x if self.as_torch else x.cpu().numpy()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Restarts every world (reseeded with ``seed``); returns (observations (num_envs, obs_dim), {})."""
        if seed is not None:
            self.env.seed(seed)
        return self._out(self.env.reset()), {}

    def step(self, actions):
        """One control step of every world; returns (observations, rewards, terminated, truncated, info), each
        (num_envs, ...), with ``info["final_obs"]``, ``episode_length`` and the ``reward_<term>`` arrays."""
        actions = torch.as_tensor(actions, dtype=torch.float32, device=self.env.torch_device)
        obs, reward, done, info = self.env.step(actions)
        out_info = {"final_obs": self._out(info["final_obs"]),
                    "episode_length": self._out(info["episode_length"]),
                    **{f"reward_{k}": self._out(v) for k, v in info["terms"].items()}}
        terminated = info["fall"] | info["clip_done"]
        return self._out(obs), self._out(reward), self._out(terminated), self._out(info["timeout"]), out_info
