"""Robustness sweeps: success rate and final distance as one disturbance at a time grows.

Each effect is swept on its own, on top of the base (nominal) task, with the same seed at every point
(common random numbers: the same starts and goals), ``num_episodes`` first episodes per point.

Effects and default strengths (``strength`` is the value reported and plotted):

* ``thrust_noise``: ``effects.thrust_noise_std`` (relative std, per step): 0, 0.05, 0.1, 0.2.
* ``wind``: mean wind speed (m/s) in a random horizontal direction per episode, plus Ornstein–Uhlenbeck
  gusts of std ``GUST_FRACTION`` × speed (τ = 1 s); drag 0.01 N·s/m per axis (the base config's drag if it
  has one) at every point, 0 included. Default speeds give 0, 0.25, 0.5 and 1 m/s² of drag acceleration
  (0, 0.675, 1.35, 2.7 m/s for the 0.027 kg Crazyflie).
* ``action_delay`` / ``observation_delay``: :class:`torchquad.transforms.ActionDelay` /
  :class:`~torchquad.transforms.ObservationDelay` of 0, 1, 2, 3 policy steps (× 20 ms).
* ``mass``: relative mass change ``s`` (``effects.mass_range = (1+s, 1+s)``; the thrust map stays nominal,
  so a heavier drone is weaker): -0.3, -0.15, -0.05, 0, 0.05, 0.15, 0.3.
* ``thrust_bias``: battery sag, fraction ``s`` of thrust lost for the whole episode
  (``effects.thrust_bias_range = (1-s, 1-s)``): 0, 0.05, 0.1, 0.2.
* ``motor_lag``: ``effects.motor_time_constant`` (s): 0, 0.025, 0.05, 0.072.

The delay transforms are imported lazily; if ``torchquad.transforms`` does not provide them (or a rollout
with them fails) the effect is listed under ``skipped`` with the reason.

"Minor disturbances" (the paper's claim of > 90 % success "under randomised thrust noise and minor
wind-like disturbances", which it does not quantify) is defined here as **thrust noise std ≤ 5 % and wind
whose mean speed produces ≤ 0.25 m/s² of drag acceleration** (0.675 m/s with drag 0.01 N·s/m on 0.027 kg,
≈ 2.5 % of g), with gusts of std 0.25 × the mean speed. The report evaluates the worst case of that
definition — both at their limits *at the same time* — and says whether success ≥ 90 % there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

from torchquad.envs import PointToPointConfig

from . import metrics as M
from .rollout import rollout_episodes

__all__ = ["EFFECTS", "robustness_report", "format_robustness_markdown", "default_grid",
           "wind_speed_for_accel", "MINOR_THRUST_NOISE", "MINOR_WIND_ACCEL", "GUST_FRACTION", "WIND_DRAG"]

WIND_DRAG = 0.01
"""Drag coefficient (N·s/m, per body axis) used by the wind sweep when the base config has none."""
GUST_FRACTION = 0.25
"""Gust (OU) std as a fraction of the mean wind speed."""
MINOR_THRUST_NOISE = 0.05
MINOR_WIND_ACCEL = 0.25
"""Limits of the "minor disturbances" definition: thrust noise std and wind drag acceleration (m/s²)."""


def _drag(cfg: PointToPointConfig) -> tuple[float, float, float]:
    return tuple(cfg.effects.drag) if cfg.effects.drag_enabled else (WIND_DRAG,) * 3


def wind_speed_for_accel(cfg: PointToPointConfig, accel: float) -> float:
    """Wind speed (m/s) whose drag pushes the (nominal-mass) drone with ``accel`` m/s² (x-axis drag)."""
    return accel * cfg.airframe.mass / _drag(cfg)[0]


def _wind_changes(cfg: PointToPointConfig, speed: float) -> dict:
    return {"effects": {"drag": _drag(cfg), "wind_mean": (float(speed), 0.0, 0.0), "wind_random_direction": True,
                        "wind_gust_std": GUST_FRACTION * float(speed), "wind_gust_tau": 1.0}}


@dataclass(frozen=True)
class Effect:
    """One sweepable effect: ``default(cfg)`` its default strengths, ``changes(cfg, s)`` the config changes
    at strength ``s``, ``transform`` the name of a ``torchquad.transforms`` class built as ``cls(s)`` (or None)."""

    name: str
    unit: str
    default: Callable[[PointToPointConfig], tuple[float, ...]]
    changes: Callable[[PointToPointConfig, float], dict]
    transform: str | None = None


EFFECTS: dict[str, Effect] = {
    "thrust_noise": Effect("thrust_noise", "thrust noise std (relative)", lambda c: (0.0, 0.05, 0.1, 0.2),
                           lambda c, s: {"effects": {"thrust_noise_std": float(s)}}),
    "wind": Effect("wind", "mean wind speed (m/s)",
                   lambda c: tuple(round(wind_speed_for_accel(c, a), 4) for a in (0.0, 0.25, 0.5, 1.0)),
                   _wind_changes),
    "action_delay": Effect("action_delay", "action latency (policy steps)", lambda c: (0, 1, 2, 3),
                           lambda c, s: {}, transform="ActionDelay"),
    "observation_delay": Effect("observation_delay", "observation latency (policy steps)", lambda c: (0, 1, 2, 3),
                                lambda c, s: {}, transform="ObservationDelay"),
    "mass": Effect("mass", "relative mass change", lambda c: (-0.3, -0.15, -0.05, 0.0, 0.05, 0.15, 0.3),
                   lambda c, s: {"effects": {"mass_range": (1.0 + s, 1.0 + s)}}),
    "thrust_bias": Effect("thrust_bias", "thrust lost (battery sag, fraction)", lambda c: (0.0, 0.05, 0.1, 0.2),
                          lambda c, s: {"effects": {"thrust_bias_range": (1.0 - s, 1.0 - s)}}),
    "motor_lag": Effect("motor_lag", "motor time constant (s)", lambda c: (0.0, 0.025, 0.05, 0.072),
                        lambda c, s: {"effects": {"motor_time_constant": float(s)}}),
}


def default_grid(cfg: PointToPointConfig) -> dict[str, tuple[float, ...]]:
    """The default strengths of every effect for ``cfg``."""
    return {name: e.default(cfg) for name, e in EFFECTS.items()}


def _apply(cfg: PointToPointConfig, changes: Mapping) -> PointToPointConfig:
    """``cfg`` with ``changes`` (a nested ``effects`` dict changes only the fields it names)."""
    return cfg.replace(**{k: dict(v) if isinstance(v, Mapping) else v for k, v in changes.items()}) if changes else cfg


def _make_delay(name: str, steps: int):
    """A fresh ``torchquad.transforms.<name>(steps)`` (ImportError if unavailable)."""
    import importlib

    cls = getattr(importlib.import_module("torchquad.transforms"), name, None)
    if cls is None:
        raise ImportError(f"torchquad.transforms has no {name}")
    return cls(int(steps))


def _point(traj: M.Trajectories) -> dict:
    s = M.summarize(traj)
    return {
        "success_rate": s["success_rate"],
        "reach_rate": s["reach_rate"],
        "crash_rate": s["crash_rate"],
        "final_distance_median_m": s["final_distance_m"]["median"],
        "final_distance_p95_m": s["final_distance_m"]["p95"],
        "steady_state_offset_median_m": s["steady_state_offset_m"]["median"],
    }


def robustness_report(
    policy,
    base_env_config: PointToPointConfig,
    grid: Mapping[str, Sequence[float]] | None = None,
    num_episodes: int = 1024,
    seed: int = 0,
    minor: bool = True,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Sweep each effect's strength one at a time (see the module docstring).

    Args:
        grid: effect name → strengths; only the named effects are swept. ``None`` sweeps every effect of
            :data:`EFFECTS` at its default strengths.
        minor: also evaluate the "minor disturbances" worst case (thrust noise 5 % + 0.25 m/s² wind).
        progress: optional callback receiving one line per evaluated point.

    Returns:
        ``{"num_episodes", "seed", "effects": {name: {"unit", "points": [{"strength", "success_rate",
        "reach_rate", "crash_rate", "final_distance_median_m", "final_distance_p95_m",
        "steady_state_offset_median_m"}, ...]}}, "skipped": {name: reason}, "minor_disturbances": {...}}``.
    """
    grid = default_grid(base_env_config) if grid is None else dict(grid)
    unknown = sorted(set(grid) - set(EFFECTS))
    if unknown:
        raise ValueError(f"unknown effects {unknown}; known: {sorted(EFFECTS)}")
    cache: dict = {}

    def run(cfg: PointToPointConfig, transform: str | None, steps: int) -> dict:
        key = (cfg, transform if steps else None, int(steps) if transform else 0)
        try:
            if key in cache:
                return cache[key]
        except TypeError:  # unhashable config: no caching
            key = None
        transforms = [_make_delay(transform, steps)] if transform and steps else None
        result = _point(rollout_episodes(cfg, policy, num_episodes, seed=seed, transforms=transforms))
        if key is not None:
            cache[key] = result
        return result

    report = {"num_episodes": int(num_episodes), "seed": int(seed), "effects": {}, "skipped": {}}
    for name, strengths in grid.items():
        effect = EFFECTS[name]
        points = []
        try:
            for s in strengths:
                cfg = _apply(base_env_config, effect.changes(base_env_config, s))
                point = {"strength": float(s), **run(cfg, effect.transform, int(s) if effect.transform else 0)}
                if name == "wind":
                    point["drag_accel_m_s2"] = float(s) * _drag(base_env_config)[0] / base_env_config.airframe.mass
                points.append(point)
                if progress:
                    progress(f"{name} {s:g}: success {point['success_rate']:.3f}")
        except Exception as exc:  # noqa: BLE001 - delay transforms are optional / being written
            if effect.transform is None:
                raise
            report["skipped"][name] = f"{type(exc).__name__}: {exc}"
            continue
        report["effects"][name] = {"unit": effect.unit, "points": points}

    if minor:
        speed = wind_speed_for_accel(base_env_config, MINOR_WIND_ACCEL)
        changes = _wind_changes(base_env_config, speed)
        changes["effects"]["thrust_noise_std"] = MINOR_THRUST_NOISE
        point = run(_apply(base_env_config, changes), None, 0)
        report["minor_disturbances"] = {
            "definition": (f"thrust noise std <= {MINOR_THRUST_NOISE:g} (relative, per step) and wind whose mean "
                           f"speed gives <= {MINOR_WIND_ACCEL:g} m/s^2 of drag acceleration ({speed:.3f} m/s at "
                           f"drag {_drag(base_env_config)[0]:g} N s/m, mass {base_env_config.airframe.mass:g} kg), "
                           f"random horizontal direction, gusts std {GUST_FRACTION:g} x speed (tau 1 s); "
                           "evaluated at both limits simultaneously"),
            "thrust_noise_std": MINOR_THRUST_NOISE,
            "wind_speed_m_s": speed,
            "wind_drag_accel_m_s2": MINOR_WIND_ACCEL,
            **point,
            "success_at_least_90": bool(point["success_rate"] >= 0.9),
        }
        if progress:
            progress(f"minor disturbances: success {point['success_rate']:.3f}")
    return report


def format_robustness_markdown(report: Mapping) -> str:
    """One markdown table: effect, strength, success, crash rate, final distance median / p95."""
    lines = ["| effect | strength | success | crash | final dist. median (m) | p95 (m) |", "|---|---|---|---|---|---|"]

    def f(x, d=3):
        return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{d}f}"

    for name, e in report["effects"].items():
        for p in e["points"]:
            lines.append(f"| {name} | {p['strength']:g} | {100 * p['success_rate']:.1f} % | "
                         f"{100 * p['crash_rate']:.1f} % | {f(p['final_distance_median_m'])} | "
                         f"{f(p['final_distance_p95_m'])} |")
    text = "\n".join(lines) + "\n"
    for name, why in report.get("skipped", {}).items():
        text += f"\nskipped {name}: {why}"
    md = report.get("minor_disturbances")
    if md:
        text += (f"\n\nMinor disturbances ({md['definition']}): success {100 * md['success_rate']:.1f} % -> "
                 f"{'meets' if md['success_at_least_90'] else 'misses'} the paper's > 90 % claim.\n")
    return text
