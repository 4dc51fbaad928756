"""Rollout storage: one iteration's transitions of all worlds, the episode statistics, and the returns (GAE)."""

from __future__ import annotations

import torch

from wmimic.reward import REWARD_TERMS


def gae(rewards, values, dones, timeouts, final_values, last_value, gamma: float, lam: float):
    """Generalized advantage estimation over a rollout (T, N); timeouts bootstrap from the value of the final
    observation, falls do not. Returns (advantages, returns)."""
    T = rewards.shape[0]
    rewards = rewards + gamma * final_values * timeouts
    adv = torch.zeros_like(rewards)
    last = torch.zeros_like(last_value)
    for t in reversed(range(T)):
        next_value = last_value if t == T - 1 else values[t + 1]
        notdone = 1.0 - dones[t]
        delta = rewards[t] + gamma * next_value * notdone - values[t]
        last = delta + gamma * lam * notdone * last
        adv[t] = last
    return adv, adv + values


class RolloutStorage:
    """Buffers (step, world, ...) for ``num_steps`` control steps of ``num_envs`` worlds, on ``device``, with the
    running sums of the iteration's metrics. Episode returns carry across iterations (``ep_return``)."""

    def __init__(self, num_steps: int, num_envs: int, obs_dim: int, action_dim: int, device):
        T, N = num_steps, num_envs
        self.num_steps, self.num_envs = T, N
        z = lambda *shape: torch.zeros(*shape, device=device)
        self.obs, self.actions, self.means = z(T, N, obs_dim), z(T, N, action_dim), z(T, N, action_dim)
        self.rewards, self.values, self.log_probs = z(T, N), z(T, N), z(T, N)
        self.dones, self.timeouts, self.final_values = z(T, N), z(T, N), z(T, N)
        self.ep_return = z(N)
        self._device = device
        self.clear()

    def clear(self):
        """Starts a new iteration (the episode returns of unfinished episodes carry over)."""
        self.step = 0
        z = lambda: torch.zeros((), device=self._device)
        self.terms = {k: z() for k in REWARD_TERMS}  # and any other term the environment reports
        self.finished, self.falls, self.length_sum, self.return_sum = z(), z(), z(), z()
        self.fell = torch.zeros(self.num_envs, dtype=torch.bool, device=self._device)

    def add(self, obs, action, log_prob, value, mean, reward, done, info, final_value):
        """Records one control step: the policy's input and output, and what the environment answered
        (``final_value``: the value of ``info["final_obs"]``, used for timeouts)."""
        t = self.step
        self.obs[t], self.actions[t], self.log_probs[t], self.values[t], self.means[t] = obs, action, log_prob, value, mean
        self.rewards[t] = reward
        self.dones[t] = done.float()
        self.timeouts[t] = info["timeout"].float()
        self.final_values[t] = final_value * info["timeout"].float()
        for k, v in info["terms"].items():
            self.terms[k] = self.terms.get(k, 0.0) + v.mean()
        self.ep_return += reward
        self.finished += done.sum()
        self.falls += info["fall"].sum()
        self.fell |= info["fall"]
        self.length_sum += (info["episode_length"] * done).sum()
        self.return_sum += (self.ep_return * done).sum()
        self.ep_return.masked_fill_(done, 0.0)
        self.step += 1

    def compute_returns(self, last_value: torch.Tensor, gamma: float, lam: float):
        """Sets ``advantages`` and ``returns`` (T, N) of the stored steps (GAE), bootstrapped from ``last_value``
        (N,)."""
        self.advantages, self.returns = gae(self.rewards, self.values, self.dones, self.timeouts, self.final_values,
                                            last_value, gamma, lam)

    def batch(self, std: torch.Tensor) -> dict[str, torch.Tensor]:
        """Returns the rollout flattened over steps and worlds (T N, ...) for :meth:`wmimic.ppo.PPO.update`;
        ``std`` (action_dim,) is the rollout policy's."""
        T, N = self.num_steps, self.num_envs
        return {"obs": self.obs.reshape(T * N, -1), "actions": self.actions.reshape(T * N, -1),
                "log_probs": self.log_probs.reshape(-1), "advantages": self.advantages.reshape(-1),
                "returns": self.returns.reshape(-1), "means": self.means.reshape(T * N, -1), "std": std}

    def metrics(self) -> dict[str, float]:
        """Returns the iteration's rollout metrics (columns of ``metrics.csv``, which :class:`wmimic.train.Runner`
        describes)."""
        n_fin = float(self.finished)
        T = self.num_steps
        nan = float("nan")
        return {
            "reward": float(self.rewards.mean()),
            **{f"reward_{k}": float(v) / T for k, v in self.terms.items()},
            "episode_length": float(self.length_sum) / n_fin if n_fin else nan,
            "episode_return": float(self.return_sum) / n_fin if n_fin else nan,
            "fall_rate": float(self.fell.float().mean()),
            "episode_fall_fraction": float(self.falls) / n_fin if n_fin else nan,
        }
