"""The configuration of a training run, saved as ``config.json`` beside its checkpoints and inside them."""

from __future__ import annotations

import dataclasses

from wmimic.env import EnvConfig
from wmimic.ppo import PPOConfig


@dataclasses.dataclass
class TrainConfig:
    """Everything a run needs."""

    env: EnvConfig = dataclasses.field(default_factory=EnvConfig)
    ppo: PPOConfig = dataclasses.field(default_factory=PPOConfig)
    iterations: int = 0
    """Iterations to run (0: until ``minutes``)."""
    minutes: float = 0.0
    """Wall-clock budget [min] (0: until ``iterations``)."""
    seed: int = 0
    device: str = "cpu"
    out: str = "runs/walk"
    """Run directory."""
    eval_every: int = 50
    """Iterations between evaluations that pick ``best.pt`` (and after the run's last iteration); 0: none, and
    ``best.pt`` is not written."""
    save_every: int = 1
    """Iterations between writes of the resumable ``last.pt`` (and after the run's last iteration or a stop). A
    write took 81 ms of a 1.5 s iteration on an H100 (bench/RESULTS.md); with more than 1, a crash or a NaN loses
    the iterations since the last write."""
    eval_envs: int = 16
    """Episodes (worlds) of each evaluation, from fixed start times spread over the clip (wmimic.evaluation)."""
    eval_seconds: float = 10.0
    """Length of the evaluation episodes [s] (a clip that does not loop ends sooner, at its end)."""
    matmul_precision: str = "highest"
    """``torch.set_float32_matmul_precision`` for the networks: ``highest`` keeps full float32 (PyTorch's default),
    ``high`` lets CUDA run float32 matrix products on TF32 tensor cores (``bench/profile_train.py`` times it as its
    ``high`` variant), ``medium`` allows bfloat16."""

    def to_dict(self) -> dict:
        """Returns the configuration as nested plain dicts (what ``config.json`` and checkpoints hold)."""
        return dataclasses.asdict(self)

    def validate(self):
        """Raises ValueError naming the field of a setting out of range."""
        if self.iterations < 0 or self.minutes < 0:
            raise ValueError(f"iterations {self.iterations} and minutes {self.minutes} must not be negative")
        if self.iterations == 0 and self.minutes == 0:
            raise ValueError("either iterations or minutes must be positive (both are 0: the run would not end)")
        if self.env.num_envs < 1:
            raise ValueError(f"env.num_envs must be at least 1, got {self.env.num_envs}")
        if not self.env.time_limit > 0:
            raise ValueError(f"env.time_limit must be positive, got {self.env.time_limit}")
        if self.matmul_precision not in ("highest", "high", "medium"):
            raise ValueError(f"matmul_precision {self.matmul_precision!r}: expected highest, high or medium")
        if self.save_every < 1:
            raise ValueError(f"save_every {self.save_every} must be at least 1")
        if self.eval_every < 0 or self.eval_envs < 1 or not self.eval_seconds > 0:
            raise ValueError(f"eval_every {self.eval_every} must not be negative, eval_envs {self.eval_envs} must be "
                             f"at least 1 and eval_seconds {self.eval_seconds} positive")

    @staticmethod
    def from_dict(doc: dict) -> TrainConfig:
        """Returns the configuration of ``doc`` (a config.json or a checkpoint's ``config``), also of earlier wmimic
        versions: a document without ``env.obs`` gets DeepMimic's observation, which those runs used; their
        ``env.allowed_contacts`` (the bodies that may touch the ground) is accepted when it is the feet, the
        character's default, and refused otherwise."""
        env_doc = dict(doc["env"])
        env_doc.setdefault("obs", "deepmimic")
        allowed = env_doc.pop("allowed_contacts", None)
        if allowed is not None and sorted(allowed) != ["left_ankle", "right_ankle"]:
            raise ValueError(f"env.allowed_contacts {allowed}: a configuration of an earlier wmimic with a fall set "
                             f"other than the feet; give it as env.fall_contacts")
        for key in ("fall_contacts", "target_steps"):
            if env_doc.get(key) is not None:
                env_doc[key] = tuple(env_doc[key])
        env = EnvConfig(**env_doc)
        ppo = PPOConfig(**{**doc["ppo"], "hidden": tuple(doc["ppo"]["hidden"])})
        rest = {k: v for k, v in doc.items() if k not in ("env", "ppo")}
        return TrainConfig(env=env, ppo=ppo, **rest)
