"""Configuration of the PPO navigation recipe: dataclasses, presets and ``key=value`` overrides.

Three presets (``preset=<name>`` on the command line):

* ``paper`` (default): the seed paper's setup -- 4096 envs, 10 M env steps, actor and critic MLPs of
  2 × 128 ReLU, GAE, entropy regularisation; the values the paper leaves open follow Isaac Lab's rsl_rl
  agent (24 steps per env per iteration, 5 epochs × 4 minibatches, adaptive-KL learning rate).
* ``isaaclab``: Isaac Lab's rsl_rl agent exactly (``../shared/reference/task_spec.md``): [64, 64] ELU,
  entropy 0, 200 iterations × 98 304 frames, seed 42, on Isaac Lab's own task variant
  (fixed start, no goal bonus, 499-step time-out).
* ``fast``: chosen by measurement to reach ≥ 95 % held-goal success in seconds on a 2-core CPU and to
  hover within a centimetre soon after (see README's results table and ``bench/time_to_success.py``):
  1024 envs, 64 × 64 ReLU, initial action std 0.3, running observation normalisation, no entropy bonus,
  a moving average of the actor (decay 0.8 per iteration) as the evaluated/deployed policy, and three
  precision measures: a sharp precision term in the training reward (``env.reward.precision=20``,
  ``precision_scale=0.1``), log-scaled goal features for both networks (``model.goal_log_scale=0.02``)
  and GAE λ 0.99. The observation and action interface and the success test are the paper's.
* ``fast_dr``: ``fast`` trained with domain randomisation (mass, inertia, thrust-to-weight, moment scale),
  thrust noise and sag, wind with gusts and drag, motor lag, one step of action latency and sensor noise,
  without ``fast``'s precision measures (measured more robust without them); ``bench/robustness.py``
  compares it with ``fast`` on the robustness grid.

Any field can be overridden with dotted ``section.field=value`` arguments, e.g.
``python -m recipes.ppo_navigation preset=fast env.num_envs=512 optim.lr=3e-4 seed=3``.
"""

from __future__ import annotations

import ast
import dataclasses
import typing
from dataclasses import dataclass, field
from typing import Any

from torchquad.envs import EffectsConfig, PointToPointConfig, RewardConfig

__all__ = ["TrainConfig", "PRESETS", "make_config", "apply_overrides", "config_to_dict"]


@dataclass
class CollectorConfig:
    steps_per_env: int = 24          # rollout length per env per iteration
    total_frames: int = 10_000_000   # env steps over the whole run (all envs)
    max_iterations: int = 0          # > 0 stops after this many iterations regardless of frames
    max_train_seconds: float = 0.0   # > 0 stops once the training clock passes this many seconds


@dataclass
class LossConfig:
    gamma: float = 0.99
    lmbda: float = 0.95
    clip_epsilon: float = 0.2
    entropy_coeff: float = 0.005
    critic_coeff: float = 1.0
    clip_value: bool = True
    loss_critic_type: str = "l2"
    normalize_advantage: bool = True


@dataclass
class OptimConfig:
    lr: float = 5e-4
    schedule: str = "adaptive_kl"    # "adaptive_kl" | "constant" | "linear"
    desired_kl: float = 0.01
    # > 0: anneal the adaptive-KL target geometrically from desired_kl to this value over the run
    # (progress = the larger of frames / total_frames and train time / max_train_seconds). Meant to stop the
    # hover point wandering between updates; measured on the fast preset it slowed learning so much that
    # 2 of 2 seeds never succeeded within 45 s (annealing to 5e-4), so it is off in every preset.
    desired_kl_final: float = 0.0
    lr_min: float = 1e-5
    lr_max: float = 1e-2
    max_grad_norm: float = 1.0
    num_epochs: int = 5
    num_minibatches: int = 4


@dataclass
class ModelConfig:
    actor_hidden: tuple[int, ...] = (128, 128)
    critic_hidden: tuple[int, ...] = (128, 128)
    activation: str = "relu"
    init_std: float = 1.0
    normalize_observations: bool = False
    # > 0: keep an exponential moving average of the actor (decay per iteration) and use it for
    # evaluation, checkpoints' deployable policy and export. Averaging over iterations cancels the
    # iteration-to-iteration wander of the hover point that on-policy updates cause.
    ema_decay: float = 0.0
    # > 0: the networks see the body-frame goal vector as sign(g)·ln(1 + |g|/scale) (m), which resolves
    # centimetres near the goal (models.GoalLogFeatures); 0 = the raw vector
    goal_log_scale: float = 0.0


@dataclass
class LoggerConfig:
    backend: str = "csv"             # "csv" | "tensorboard" | "wandb" | "" (none besides metrics.csv)
    project: str = "torchquad"
    progress_bar: bool = True


@dataclass
class EvalConfig:
    interval: int = 0                # evaluate every N iterations during training (0 = only at the end)
    episodes: int = 1024             # episodes of the in-training evaluation (off the training clock)
    final_episodes: int = 4096       # episodes of the final evaluation
    final: bool = True               # run the full evaluation + figures at the end
    stop_at_success: float = 0.0     # > 0: stop once an in-training evaluation reaches this success rate


@dataclass
class Sim2RealConfig:
    """TorchRL transforms between the env and the policy during training (all off by default)."""
    action_delay: int = 0            # policy steps (× step_dt) between the policy's action and its effect
    observation_delay: int = 0       # policy steps the observation lags the simulator state
    noise_lin_vel: float = 0.0       # Gaussian observation noise std per group: m/s,
    noise_ang_vel: float = 0.0       # rad/s,
    noise_projected_gravity: float = 0.0  # unit vector components,
    noise_goal: float = 0.0          # m

    @property
    def enabled(self) -> bool:
        return bool(self.action_delay or self.observation_delay or self.noise_lin_vel or self.noise_ang_vel
                    or self.noise_projected_gravity or self.noise_goal)


@dataclass
class TrainConfig:
    preset: str = "paper"
    seed: int = 0
    threads: int = 0                 # torch threads (0 = min(2, cores))
    run_dir: str = ""                # "" = runs/<preset>-seed<seed>-<timestamp>
    resume: bool = True              # continue from run_dir/checkpoints/last.pt if it exists
    checkpoint_interval: int = 10    # iterations between checkpoints (always one at the end)
    env: PointToPointConfig = field(default_factory=PointToPointConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    sim2real: Sim2RealConfig = field(default_factory=Sim2RealConfig)

    @property
    def frames_per_batch(self) -> int:
        return self.env.num_envs * self.collector.steps_per_env


def _paper() -> TrainConfig:
    return TrainConfig(preset="paper")


def _isaaclab() -> TrainConfig:
    return TrainConfig(
        preset="isaaclab",
        seed=42,
        env=PointToPointConfig.isaac_lab(),
        collector=CollectorConfig(steps_per_env=24, total_frames=200 * 4096 * 24),
        loss=LossConfig(entropy_coeff=0.0),
        model=ModelConfig(actor_hidden=(64, 64), critic_hidden=(64, 64), activation="elu"),
    )


def _fast() -> TrainConfig:
    return TrainConfig(
        preset="fast",
        # the paper's task, plus a sharp precision term in the training reward (the goal condition, the
        # observation and the action interface are the paper's; evaluation judges 0.2 m / 0.1 m as always)
        env=PointToPointConfig(num_envs=1024, compile_physics=False,
                               reward=RewardConfig(precision=20.0, precision_scale=0.1)),
        collector=CollectorConfig(steps_per_env=24, total_frames=8_000_000),
        # lambda 0.99: advantages lean on returns more than on the critic, whose small errors near the goal
        # otherwise bias the hover point by centimetres (README, Results: ablation)
        loss=LossConfig(entropy_coeff=0.0, lmbda=0.99),
        model=ModelConfig(actor_hidden=(64, 64), critic_hidden=(64, 64), activation="relu", init_std=0.3,
                          normalize_observations=True, goal_log_scale=0.02, ema_decay=0.8),
        optim=OptimConfig(num_epochs=5, num_minibatches=4),
    )


def _fast_dr() -> TrainConfig:
    """``fast`` trained under domain randomisation and disturbances, for robustness (issue: sim-to-real)."""
    cfg = _fast()
    effects = EffectsConfig(
        thrust_noise_std=0.1,
        thrust_bias_range=(0.85, 1.0),
        mass_range=(0.75, 1.3),
        inertia_range=(0.8, 1.2),
        thrust_to_weight_range=(0.9, 1.1),
        moment_scale_range=(0.8, 1.2),
        wind_mean=(1.35, 0.0, 0.0),
        wind_random_direction=True,
        wind_gust_std=0.34,
        drag=(0.01, 0.01, 0.01),
        motor_time_constant=0.03,
    )
    cfg.preset = "fast_dr"
    # fast's precision measures off: under these disturbances the stiffer precise policy measured less
    # robust (bench/robustness.py: >= 90 % up to 1.35 m/s of wind and 1 step of latency, against 2.7 m/s
    # and 2 steps without them), and robustness is what this preset is for
    cfg.env = cfg.env.replace(effects=effects, reward=RewardConfig())
    cfg.model.goal_log_scale = 0.0
    cfg.loss.lmbda = 0.95
    cfg.sim2real = Sim2RealConfig(action_delay=1, noise_lin_vel=0.02, noise_ang_vel=0.05,
                                  noise_projected_gravity=0.01, noise_goal=0.01)
    cfg.collector.total_frames = 12_000_000
    return cfg


PRESETS = {"paper": _paper, "isaaclab": _isaaclab, "fast": _fast, "fast_dr": _fast_dr}


def _convert(value: str, annotation: Any) -> Any:
    """Parse a command-line string into the type of a dataclass field."""
    origin = typing.get_origin(annotation)
    if annotation is bool:
        if value.lower() in ("1", "true", "yes", "on"):
            return True
        if value.lower() in ("0", "false", "no", "off"):
            return False
        raise ValueError(f"expected a boolean, got {value!r}")
    if annotation is str:
        return value
    if annotation in (int, float):
        return annotation(value)
    parsed = ast.literal_eval(value)
    if origin is tuple:
        return tuple(parsed) if isinstance(parsed, (list, tuple)) else (parsed,)
    return parsed


def _set_path(obj, path: list[str], raw: str):
    """Return a copy of ``obj`` with the field at ``path`` set from the string ``raw``."""
    name = path[0]
    fields = {f.name: f for f in dataclasses.fields(obj)}
    if name not in fields:
        raise KeyError(f"unknown config key {name!r} in {type(obj).__name__}; known: {sorted(fields)}")
    hints = typing.get_type_hints(type(obj))
    current = getattr(obj, name)
    if len(path) == 1:
        try:
            value = _convert(raw, hints[name])
        except (ValueError, SyntaxError) as err:
            raise ValueError(f"cannot parse {name}={raw!r} as {hints[name]}: {err}") from None
    else:
        value = _set_path(current, path[1:], raw)
    if dataclasses.is_dataclass(obj) and getattr(type(obj), "__dataclass_params__").frozen:
        return dataclasses.replace(obj, **{name: value})
    obj = dataclasses.replace(obj)
    setattr(obj, name, value)
    return obj


def apply_overrides(cfg: TrainConfig, overrides: list[str]) -> TrainConfig:
    """Apply ``section.field=value`` strings (frozen env configs are re-validated on replace)."""
    for item in overrides:
        if "=" not in item:
            raise ValueError(f"override must look like key=value, got {item!r}")
        key, raw = item.split("=", 1)
        if key == "preset":
            continue
        cfg = _set_path(cfg, key.split("."), raw)
    return cfg


def make_config(overrides: list[str] | None = None) -> TrainConfig:
    """The preset named by ``preset=...`` (default ``paper``) with the other overrides applied."""
    overrides = list(overrides or [])
    preset = "paper"
    for item in overrides:
        if item.startswith("preset="):
            preset = item.split("=", 1)[1]
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {preset!r}")
    return apply_overrides(PRESETS[preset](), overrides)


def config_to_dict(cfg) -> dict:
    """A JSON-serialisable dict of a (nested) dataclass config."""
    return dataclasses.asdict(cfg)
