"""PPO (clipped surrogate, GAE) in PyTorch for the imitation environment, with DeepMimic's network sizes."""

from __future__ import annotations

import dataclasses
import math

import torch
from torch import nn


@dataclasses.dataclass
class PPOConfig:
    """PPO hyperparameters. Defaults favour thousands of worlds on a GPU; DeepMimic's values are noted."""

    num_steps: int = 32
    """Control steps per world per iteration (rollout horizon)."""
    num_epochs: int = 5
    """Passes over each rollout."""
    num_minibatches: int = 4
    """Minibatches per pass."""
    gamma: float = 0.95
    """Discount (DeepMimic 0.95)."""
    lam: float = 0.95
    """GAE lambda (DeepMimic 0.95)."""
    clip: float = 0.2
    """Ratio clip of the surrogate (DeepMimic 0.2)."""
    lr: float = 3e-4
    """Adam learning rate of both networks (DeepMimic: SGD with momentum, 5e-5 policy, 1e-2 value)."""
    desired_kl: float = 0.01
    """Adaptive learning rate (as rsl_rl): before each minibatch's step, the analytic KL divergence of the current
    Gaussian policy from the rollout's (:func:`gaussian_kl`, from the stored means and standard deviations, averaged
    over the minibatch) divides the rate by 1.5 when above twice this and multiplies it by 1.5 below half of it
    (within [1e-5, 1e-2]); 0 keeps ``lr`` fixed. The rate thus ramps up from the start of each update (where the KL
    is 0) and falls back once the policy has moved; the sampled estimate mean(log p_rollout - log p) is logged
    beside it as ``approx_kl``."""
    value_coef: float = 1.0
    """Weight of the value loss."""
    max_grad_norm: float = 1.0
    """Gradient-norm clip."""
    init_std: float = 0.2
    """Initial action standard deviation in normalized units (DeepMimic: 0.05, fixed)."""
    learn_std: bool = True
    """Learn the log-std (per action dimension); False keeps it at init_std as DeepMimic does."""
    hidden: tuple[int, ...] = (1024, 512)
    """Hidden ReLU layers of the policy and of the value network (DeepMimic 1024, 512)."""
    obs_clip: float = 5.0
    """Normalized observations are clipped to +-obs_clip."""

    @staticmethod
    def cpu() -> PPOConfig:
        """The CPU default of ``wmimic train`` (64 worlds): 16 steps per iteration and 256-128 networks."""
        return PPOConfig(num_steps=16, hidden=(256, 128))


class Normalizer(nn.Module):
    """Running mean and variance of observations (parallel-merged batch statistics), saved with the policy."""

    def __init__(self, dim: int, eps: float = 1e-2):
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("var", torch.ones(dim, dtype=torch.float64))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.eps = eps

    @torch.no_grad()
    def update(self, x: torch.Tensor):
        """Merges the batch ``x`` (..., dim) into the statistics."""
        x = x.reshape(-1, x.shape[-1]).to(torch.float64)
        self.merge(x.mean(0), x.var(0, unbiased=False), float(x.shape[0]))

    @torch.no_grad()
    def merge(self, mean: torch.Tensor, var: torch.Tensor, count: float):
        """Merges statistics of ``count`` samples with mean ``mean`` and (population) variance ``var``."""
        total = self.count + count
        delta = mean - self.mean
        self.mean += delta * count / total
        self.var.copy_((self.var * self.count + var * count + delta ** 2 * self.count * count / total) / total)
        self.count.copy_(total)

    def forward(self, x: torch.Tensor, clip: float) -> torch.Tensor:
        """Returns ``x`` (..., dim) normalized by the running statistics and clipped to +-``clip``."""
        std = torch.sqrt(self.var + self.eps ** 2).to(x.dtype)
        return torch.clamp((x - self.mean.to(x.dtype)) / std, -clip, clip)


def _mlp(sizes: list[int]) -> nn.Sequential:
    layers = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class ActorCritic(nn.Module):
    """Gaussian policy and value function on normalized observations."""

    def __init__(self, obs_dim: int, action_dim: int, cfg: PPOConfig):
        super().__init__()
        self.cfg = cfg
        self.normalizer = Normalizer(obs_dim)
        self.actor = _mlp([obs_dim, *cfg.hidden, action_dim])
        self.critic = _mlp([obs_dim, *cfg.hidden, 1])
        nn.init.uniform_(self.actor[-1].weight, -0.01, 0.01)
        nn.init.zeros_(self.actor[-1].bias)
        log_std = torch.full((action_dim,), math.log(cfg.init_std))
        if cfg.learn_std:
            self.log_std = nn.Parameter(log_std)
        else:
            self.register_buffer("log_std", log_std)

    def _norm(self, obs):
        return self.normalizer(obs, self.cfg.obs_clip)

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Normal:
        """Returns the policy's Gaussian over actions (N, action_dim) for raw observations ``obs`` (N, obs_dim)."""
        mean = self.actor(self._norm(obs))
        return torch.distributions.Normal(mean, self.log_std.exp().expand_as(mean))

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """Returns the value function's estimate (N,) for raw observations ``obs`` (N, obs_dim)."""
        return self.critic(self._norm(obs)).squeeze(-1)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, deterministic: bool = False):
        """Returns (actions (N, action_dim), their log-probabilities (N,), the values of ``obs`` (N,), the policy's
        means (N, action_dim)); the rollout keeps the means for the analytic KL of the update. ``deterministic``
        returns the means as the actions."""
        dist = self.distribution(obs)
        action = dist.mean if deterministic else dist.sample()
        return action, dist.log_prob(action).sum(-1), self.value(obs), dist.mean


def gaussian_kl(mean0: torch.Tensor, std0: torch.Tensor, mean1: torch.Tensor, std1: torch.Tensor) -> torch.Tensor:
    """Returns KL(N0 || N1) of diagonal Gaussians, summed over the last axis:
    sum log(s1 / s0) + (s0^2 + (m0 - m1)^2) / (2 s1^2) - 1/2."""
    return (torch.log(std1 / std0) + (std0.square() + (mean0 - mean1).square()) / (2.0 * std1.square()) - 0.5).sum(-1)


def explained_variance(values: torch.Tensor, returns: torch.Tensor) -> float:
    """Returns 1 - Var(returns - values) / Var(returns): 1 for a perfect value function, 0 for a constant one (NaN
    when the returns do not vary)."""
    var = float(returns.var())
    return float("nan") if var == 0.0 else 1.0 - float((returns - values).var()) / var


class PPO:
    """The PPO algorithm: clipped-surrogate epochs over a rollout with the adaptive learning rate, on ``model``.
    ``after_backward(model)`` runs after each backward pass (distributed gradient averaging), ``reduce_mean(x)``
    averages the KL over ranks so that the rate stays the same everywhere, ``check(name, tensor)`` guards each loss
    (the NaN check)."""

    def __init__(self, model: ActorCritic, cfg: PPOConfig, seed: int, after_backward=None, reduce_mean=None):
        self.model, self.cfg = model, cfg
        self.optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr)
        self.generator = torch.Generator().manual_seed(seed)
        self.after_backward, self.reduce_mean = after_backward, reduce_mean

    def state_dict(self) -> dict:
        """Returns the optimizer's state and the minibatch generator's, which resuming restores."""
        return {"optimizer": self.optimizer.state_dict(), "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict):
        """Restores a :meth:`state_dict`."""
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"])

    def update(self, batch: dict[str, torch.Tensor], check=None) -> dict[str, float]:
        """Clipped-surrogate PPO epochs over a flattened rollout ``batch``: obs, actions, log_probs, advantages,
        returns, and the rollout policy's ``means`` (n, action_dim) and ``std`` (action_dim,). Returns the mean
        losses, the analytic (``kl``, which drives the adaptive rate) and sampled (``approx_kl``) KL from the rollout
        policy, the fraction of samples whose ratio was clipped, the policy's entropy and mean standard deviation,
        and the learning rate."""
        model, cfg, optimizer = self.model, self.cfg, self.optimizer
        n = batch["obs"].shape[0]
        adv = batch["advantages"]
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        size = max(1, n // cfg.num_minibatches)
        stats = dict.fromkeys(("policy_loss", "value_loss", "approx_kl", "kl", "clip_fraction", "entropy"), 0.0)
        count = 0
        for _ in range(cfg.num_epochs):
            perm = torch.randperm(n, generator=self.generator, device="cpu").to(adv.device)
            for start in range(0, n - size + 1, size):
                idx = perm[start:start + size]
                dist = model.distribution(batch["obs"][idx])
                logp = dist.log_prob(batch["actions"][idx]).sum(-1)
                ratio = torch.exp(logp - batch["log_probs"][idx])
                a = adv[idx]
                policy_loss = -torch.min(ratio * a, torch.clamp(ratio, 1 - cfg.clip, 1 + cfg.clip) * a).mean()
                value_loss = (model.value(batch["obs"][idx]) - batch["returns"][idx]).pow(2).mean()
                loss = policy_loss + cfg.value_coef * value_loss
                if check is not None:
                    check("loss", loss)
                with torch.no_grad():  # the policy this minibatch's step starts from, against the rollout's
                    kl_t = torch.stack([gaussian_kl(batch["means"][idx], batch["std"], dist.mean, dist.stddev).mean(),
                                        (batch["log_probs"][idx] - logp).mean()])
                    if self.reduce_mean is not None:
                        kl_t = self.reduce_mean(kl_t)
                    kl = float(kl_t[0])
                    stats["kl"] += kl
                    stats["approx_kl"] += float(kl_t[1])
                    stats["clip_fraction"] += float(((ratio - 1.0).abs() > cfg.clip).float().mean())
                    stats["entropy"] += float(dist.entropy().sum(-1).mean())
                    stats["policy_loss"] += float(policy_loss)
                    stats["value_loss"] += float(value_loss)
                optimizer.zero_grad()
                loss.backward()
                if self.after_backward is not None:
                    self.after_backward(model)
                nn.utils.clip_grad_norm_(model.parameters(), cfg.max_grad_norm)
                optimizer.step()
                if cfg.desired_kl > 0:
                    for group in optimizer.param_groups:
                        if kl > 2 * cfg.desired_kl:
                            group["lr"] = max(1e-5, group["lr"] / 1.5)
                        elif kl < cfg.desired_kl / 2:
                            group["lr"] = min(1e-2, group["lr"] * 1.5)
                count += 1
        stats = {k: v / max(count, 1) for k, v in stats.items()}
        stats["action_std"] = float(model.log_std.detach().exp().mean())
        stats["lr"] = optimizer.param_groups[0]["lr"]
        return stats
