"""Configuration of the point-to-point navigation task (the seed task).

Defaults reproduce Isaac Lab's ``Isaac-Quadcopter-Direct-v0`` numbers plus the paper's choices:
random start positions and a goal-reached bonus. ``PointToPointConfig.isaac_lab()`` gives Isaac Lab's
exact task (fixed start, no bonus, 499-step time-out).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from ..airframe import Airframe, crazyflie2
from ..dynamics import INTEGRATORS

__all__ = ["PointToPointConfig", "RewardConfig", "EffectsConfig"]

Range = tuple[float, float]


def _check_range(name: str, value: Range, low: float = -math.inf, high: float = math.inf) -> None:
    if len(value) != 2 or not all(math.isfinite(v) for v in value) or value[0] > value[1]:
        raise ValueError(f"{name} must be a finite (low, high) pair with low <= high, got {value!r}")
    if value[0] < low or value[1] > high:
        raise ValueError(f"{name} must lie within [{low}, {high}], got {value!r}")


def _check(name: str, ok: bool, allowed: str, value: Any) -> None:
    if not ok:
        raise ValueError(f"{name} must be {allowed}, got {value!r}")


@dataclass(frozen=True)
class RewardConfig:
    """Per-step reward ``step_dt · (lin_vel·|v_b|² + ang_vel·|ω_b|² + distance·(1 - tanh(d/distance_scale))
    + goal_bonus · 1[d < goal_radius and |v_b| < goal_speed] + precision·(1 - tanh(d/precision_scale)))``.

    ``goal_bonus`` is the paper's addition (it gives no value): torchquad uses 10.0 per second of holding the
    goal, two thirds of the distance term's maximum, so that stopping precisely pays more than drifting
    near the goal. ``goal_bonus=0`` gives Isaac Lab's reward exactly.

    ``precision`` (off by default, so the default is the paper's reward) is a second, sharper distance term
    for centimetre hovering: the paper's term has a slope of only ``distance / distance_scale`` = 19 per m
    and s near the goal, which leaves the learned hover point several centimetres of slack; ``precision=20,
    precision_scale=0.1`` (the ``fast`` recipe preset) adds a slope of 200 within ~10 cm and nothing far away.
    Units: weights per second of flight, scales in m. Each term is reported separately under
    ``("info", "reward_terms")`` in the order of ``REWARD_TERM_NAMES``.
    """

    lin_vel: float = -0.05
    ang_vel: float = -0.01
    distance: float = 15.0
    distance_scale: float = 0.8
    goal_bonus: float = 10.0
    goal_radius: float = 0.2
    goal_speed: float = 0.1
    precision: float = 0.0           # per s; 0 = the paper's reward
    precision_scale: float = 0.1     # m

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            _check(f"reward.{f.name}", isinstance(v, (int, float)) and math.isfinite(v), "a finite number", v)
        _check("reward.distance_scale", self.distance_scale > 0, "> 0 (m)", self.distance_scale)
        _check("reward.goal_radius", self.goal_radius > 0, "> 0 (m)", self.goal_radius)
        _check("reward.goal_speed", self.goal_speed > 0, "> 0 (m/s)", self.goal_speed)
        _check("reward.precision_scale", self.precision_scale > 0, "> 0 (m)", self.precision_scale)


@dataclass(frozen=True)
class EffectsConfig:
    """Physical disturbances and realism effects, all **off** by default (the seed has none).

    Attributes:
        thrust_noise_std: per-control-step multiplicative thrust noise, relative std (e.g. 0.05 = 5 %).
        thrust_bias_range: per-episode thrust multiplier drawn from U(range) (battery sag), e.g. (0.9, 1.0).
        wind_mean: mean wind velocity, world frame, m/s.
        wind_gust_std: stationary std of the Ornstein–Uhlenbeck gust *velocity*, m/s (per axis).
        wind_gust_tau: gust correlation time, s.
        wind_random_direction: rotate ``wind_mean`` by a random yaw each episode (same speed).
        drag: body-frame linear drag coefficients, N·s/m; wind acts on the drone only through this drag,
            which opposes the air-relative velocity. Wind with zero drag is rejected. A Crazyflie-class
            value is ~0.01 N·s/m (Förster 2015 at hover rpm): 1 m/s of wind then pushes with 0.37 m/s².
        motor_time_constant: first-order lag of thrust and moments, s (0 = none; Crazyflie 0.025–0.072).
        rotor_failure_prob: probability per episode that a fault happens at a random time.
        rotor_failure_thrust: remaining thrust fraction of the failed rotor's share (0 = total loss).
        mass_range / inertia_range / thrust_to_weight_range / moment_scale_range: per-episode domain
            randomisation, multipliers of the nominal value drawn from U(range); ``(1, 1)`` disables.
    """

    thrust_noise_std: float = 0.0
    thrust_bias_range: Range = (1.0, 1.0)
    wind_mean: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wind_gust_std: float = 0.0
    wind_gust_tau: float = 1.0
    wind_random_direction: bool = False
    drag: tuple[float, float, float] = (0.0, 0.0, 0.0)
    motor_time_constant: float = 0.0
    rotor_failure_prob: float = 0.0
    rotor_failure_thrust: float = 0.0
    mass_range: Range = (1.0, 1.0)
    inertia_range: Range = (1.0, 1.0)
    thrust_to_weight_range: Range = (1.0, 1.0)
    moment_scale_range: Range = (1.0, 1.0)

    def __post_init__(self) -> None:
        _check("effects.thrust_noise_std", 0 <= self.thrust_noise_std <= 1, "in [0, 1]", self.thrust_noise_std)
        _check_range("effects.thrust_bias_range", self.thrust_bias_range, 0.0, 2.0)
        _check("effects.wind_gust_std", self.wind_gust_std >= 0, ">= 0 (m/s)", self.wind_gust_std)
        _check("effects.wind_gust_tau", self.wind_gust_tau > 0, "> 0 (s)", self.wind_gust_tau)
        _check("effects.wind_mean", len(self.wind_mean) == 3 and all(math.isfinite(w) for w in self.wind_mean),
               "3 finite values (m/s)", self.wind_mean)
        _check("effects.drag", len(self.drag) == 3 and all(math.isfinite(d) and d >= 0 for d in self.drag),
               "3 finite values >= 0 (N·s/m)", self.drag)
        _check("effects.motor_time_constant", 0 <= self.motor_time_constant <= 1, "in [0, 1] s",
               self.motor_time_constant)
        _check("effects.rotor_failure_prob", 0 <= self.rotor_failure_prob <= 1, "in [0, 1]", self.rotor_failure_prob)
        _check("effects.rotor_failure_thrust", 0 <= self.rotor_failure_thrust <= 1, "in [0, 1]",
               self.rotor_failure_thrust)
        for name in ("mass_range", "inertia_range", "thrust_to_weight_range", "moment_scale_range"):
            _check_range(f"effects.{name}", getattr(self, name), 0.05, 20.0)
        if self.wind_enabled and not self.drag_enabled:
            raise ValueError("effects.drag must be > 0 on some axis when wind is enabled: wind acts through drag")

    @property
    def wind_enabled(self) -> bool:
        return any(w != 0 for w in self.wind_mean) or self.wind_gust_std > 0

    @property
    def drag_enabled(self) -> bool:
        return any(d > 0 for d in self.drag)

    @property
    def randomizes_body(self) -> bool:
        return any(getattr(self, n) != (1.0, 1.0) for n in ("mass_range", "inertia_range"))


@dataclass(frozen=True)
class PointToPointConfig:
    """Everything that defines the task. All lengths in m, times in s, angles in rad.

    Timing: ``physics_dt`` (0.01 s, 100 Hz) × ``decimation`` (2) = ``step_dt`` (0.02 s, 50 Hz policy);
    an episode lasts ``episode_length_s`` (10 s = 500 policy steps). ``isaac_lab_timeout=True`` ends an
    unbroken episode after 499 steps, as Isaac Lab's counter does. Time-outs are *truncations*.

    Resets: ``start_mode="random"`` (paper) draws the start uniformly from the start box with at least
    ``min_start_goal_distance`` to the goal; ``"fixed"`` (Isaac Lab) starts at ``fixed_start``. Goals are
    drawn in the world box ``goal_x/y/z_range`` (``goal_mode="world"``), or as an offset from the start in
    the start's *heading* frame (``goal_mode="relative"``, ranges ``goal_offset_x/y/z_range``), e.g. behind
    and above the drone. Start attitude: tilt up to ``start_tilt_max`` and yaw uniform in
    ``start_yaw_range``; start velocities Gaussian with the given std.
    """

    num_envs: int = 4096
    device: str = "cpu"
    physics_dt: float = 0.01
    decimation: int = 2
    episode_length_s: float = 10.0
    isaac_lab_timeout: bool = False
    stagger_first_episode: bool = True
    integrator: str = "semi_implicit_euler"
    compile_physics: bool = False
    airframe: Airframe = field(default_factory=crazyflie2)
    gravity: float = 9.81
    # PhysX rigid-body defaults that Isaac Lab inherits; the bound keeps exploring policies finite.
    max_angular_speed: float = 100.0
    angular_damping: float = 0.05
    # terminations ("died")
    min_height: float = 0.1
    max_height: float = 2.0
    # resets
    start_mode: str = "random"
    fixed_start: tuple[float, float, float] = (0.0, 0.0, 0.5)
    start_x_range: Range = (-2.0, 2.0)
    start_y_range: Range = (-2.0, 2.0)
    start_z_range: Range = (0.5, 1.5)
    min_start_goal_distance: float = 0.5
    goal_mode: str = "world"
    goal_x_range: Range = (-2.0, 2.0)
    goal_y_range: Range = (-2.0, 2.0)
    goal_z_range: Range = (0.5, 1.5)
    goal_offset_x_range: Range = (-2.0, 2.0)
    goal_offset_y_range: Range = (-2.0, 2.0)
    goal_offset_z_range: Range = (0.0, 1.0)
    start_tilt_max: float = 0.0
    start_yaw_range: Range = (0.0, 0.0)
    start_lin_vel_std: float = 0.0
    start_ang_vel_std: float = 0.0
    # Task variants. Goal shifts: a new goal every ``goal_shift_interval_s`` seconds (0 = never).
    # Waypoints: a new goal as soon as the goal condition holds (reach-and-stop), ``False`` = never.
    goal_shift_interval_s: float = 0.0
    waypoints: bool = False
    reward: RewardConfig = field(default_factory=RewardConfig)
    effects: EffectsConfig = field(default_factory=EffectsConfig)
    # what to do with NaN/inf actions: "error" raises (asynchronously on CUDA), "zero" replaces them by 0
    nonfinite_actions: str = "error"
    report_info: bool = True

    def __post_init__(self) -> None:
        _check("num_envs", isinstance(self.num_envs, int) and self.num_envs >= 1, "an int >= 1", self.num_envs)
        _check("physics_dt", isinstance(self.physics_dt, (int, float)) and 0 < self.physics_dt <= 0.1,
               "in (0, 0.1] s", self.physics_dt)
        _check("decimation", isinstance(self.decimation, int) and self.decimation >= 1, "an int >= 1",
               self.decimation)
        _check("episode_length_s", self.episode_length_s >= self.step_dt, f">= step_dt ({self.step_dt} s)",
               self.episode_length_s)
        _check("integrator", self.integrator in INTEGRATORS, f"one of {INTEGRATORS}", self.integrator)
        _check("gravity", math.isfinite(self.gravity) and self.gravity >= 0, ">= 0 (m/s²)", self.gravity)
        _check("max_angular_speed", self.max_angular_speed >= 0, ">= 0 rad/s (0 disables)", self.max_angular_speed)
        _check("angular_damping", self.angular_damping >= 0, ">= 0 (1/s)", self.angular_damping)
        _check("min_height", self.min_height < self.max_height, "< max_height", self.min_height)
        _check("start_mode", self.start_mode in ("random", "fixed"), "'random' or 'fixed'", self.start_mode)
        _check("goal_mode", self.goal_mode in ("world", "relative"), "'world' or 'relative'", self.goal_mode)
        for name in ("start_x_range", "start_y_range", "goal_x_range", "goal_y_range",
                     "goal_offset_x_range", "goal_offset_y_range", "goal_offset_z_range"):
            _check_range(name, getattr(self, name))
        for name in ("start_z_range", "goal_z_range"):
            _check_range(name, getattr(self, name), self.min_height, self.max_height)
        _check("fixed_start", self.min_height < self.fixed_start[2] < self.max_height,
               "a point with min_height < z < max_height", self.fixed_start)
        _check("min_start_goal_distance", self.min_start_goal_distance >= 0, ">= 0 (m)", self.min_start_goal_distance)
        _check("start_tilt_max", 0 <= self.start_tilt_max <= math.pi, "in [0, pi] rad", self.start_tilt_max)
        _check_range("start_yaw_range", self.start_yaw_range, -math.pi, math.pi)
        _check("start_lin_vel_std", self.start_lin_vel_std >= 0, ">= 0 (m/s)", self.start_lin_vel_std)
        _check("start_ang_vel_std", self.start_ang_vel_std >= 0, ">= 0 (rad/s)", self.start_ang_vel_std)
        _check("goal_shift_interval_s", self.goal_shift_interval_s >= 0, ">= 0 (s)", self.goal_shift_interval_s)
        _check("nonfinite_actions", self.nonfinite_actions in ("error", "zero"), "'error' or 'zero'",
               self.nonfinite_actions)

    @property
    def step_dt(self) -> float:
        """Policy period ``physics_dt · decimation``, s."""
        return self.physics_dt * self.decimation

    @property
    def max_episode_steps(self) -> int:
        """Policy steps before a time-out (500 by default, 499 with ``isaac_lab_timeout``)."""
        steps = int(round(self.episode_length_s / self.step_dt))
        return steps - 1 if self.isaac_lab_timeout else steps

    def replace(self, **changes) -> "PointToPointConfig":
        """A validated copy with some fields changed; nested ``reward``/``effects`` accept dicts."""
        for key in ("reward", "effects"):
            if isinstance(changes.get(key), dict):
                changes[key] = replace(getattr(self, key), **changes[key])
        return replace(self, **changes)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["airframe"] = {k: v for k, v in d["airframe"].items()}
        return d

    @classmethod
    def isaac_lab(cls, **changes) -> "PointToPointConfig":
        """Isaac Lab's task exactly: fixed start (0, 0, 0.5), no goal bonus, 499-step time-out."""
        base = cls(start_mode="fixed", isaac_lab_timeout=True, reward=RewardConfig(goal_bonus=0.0))
        return base.replace(**changes)
