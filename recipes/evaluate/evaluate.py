"""Evaluate a deterministic policy on the nominal task and the paper's generalisation settings.

``evaluate_policy`` runs ``num_episodes`` first episodes per setting (see :mod:`.rollout`) and reports
the metrics of :mod:`.metrics`. Settings (applied on top of the given env config):

* ``nominal``: the config as given (the paper's random start/goal distribution by default).
* ``random_orientation``: initial tilt uniform in [0, 0.5] rad about a random horizontal axis, yaw
  uniform in [-π, π].
* ``goals_behind_above``: goals placed relative to the start in its heading frame, behind and above it:
  offset x ∈ [-2, -0.5], y ∈ [-1, 1], z ∈ [0.3, 0.8] m; start z ∈ [0.5, 0.9] m.
"""

from __future__ import annotations

import dataclasses
import json
import math
import warnings
from pathlib import Path
from typing import Callable, Mapping, Sequence

import torch

from torchquad.airframe import Airframe
from torchquad.envs import EffectsConfig, PointToPointConfig, RewardConfig

from . import metrics as M
from .rollout import rollout_episodes

__all__ = [
    "SETTINGS",
    "evaluate_policy",
    "evaluate_run",
    "env_config_from_dict",
    "format_markdown",
    "to_jsonable",
    "write_json",
]

SETTINGS: dict[str, dict] = {
    "nominal": {},
    "random_orientation": {"start_tilt_max": 0.5, "start_yaw_range": (-math.pi, math.pi)},
    "goals_behind_above": {
        "goal_mode": "relative",
        "goal_offset_x_range": (-2.0, -0.5),
        "goal_offset_y_range": (-1.0, 1.0),
        "goal_offset_z_range": (0.3, 0.8),
        "start_z_range": (0.5, 0.9),
    },
}
"""Config changes of each evaluation setting (see the module docstring)."""


# ------------------------------------------------------------------------------------------ config
def _tuplify(value):
    if isinstance(value, (list, tuple)):
        return tuple(_tuplify(v) for v in value)
    return value


def _build(cls, data: Mapping, nested: Mapping[str, Callable] | None = None):
    nested = nested or {}
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        warnings.warn(f"env_config_from_dict: ignoring unknown {cls.__name__} fields {unknown}", stacklevel=3)
    kwargs = {}
    for key, value in data.items():
        if key not in names:
            continue
        if key in nested:
            kwargs[key] = nested[key](value)
        else:
            kwargs[key] = _tuplify(value)
    return cls(**kwargs)


def _airframe(value) -> Airframe:
    if isinstance(value, Airframe):
        return value
    return _build(Airframe, value)


def _sub(cls):
    def make(value):
        return value if isinstance(value, cls) else _build(cls, value)
    return make


def env_config_from_dict(data: Mapping) -> PointToPointConfig:
    """Rebuild a :class:`PointToPointConfig` from its ``to_dict()`` form (e.g. a checkpoint's
    ``config["env"]``, or the whole checkpoint config dict holding it under ``"env"``).

    Lists (from JSON or YAML) become tuples, ``reward`` / ``effects`` become :class:`RewardConfig` /
    :class:`EffectsConfig`, and ``airframe`` an :class:`Airframe` (inertia and rotor positions as nested
    tuples). Missing fields take their defaults; unknown fields are ignored with a warning.
    """
    if isinstance(data, PointToPointConfig):
        return data
    if "env" in data and isinstance(data["env"], (Mapping, PointToPointConfig)):
        return env_config_from_dict(data["env"])
    return _build(PointToPointConfig, data, {
        "airframe": _airframe, "reward": _sub(RewardConfig), "effects": _sub(EffectsConfig),
    })


# ------------------------------------------------------------------------------------------ evaluate
def evaluate_policy(
    policy,
    env_config: PointToPointConfig,
    num_episodes: int = 4096,
    seed: int = 0,
    settings: Sequence[str] = ("nominal", "random_orientation", "goals_behind_above"),
    trajectories_out: dict | None = None,
) -> dict:
    """Evaluate ``policy`` (obs → action, deterministic) on each setting.

    Returns a JSON-ready dict ``{"num_episodes", "seed", "definitions", "settings": {name: {"changes",
    "metrics", "normalized_distance"}}}`` where ``metrics`` is :func:`metrics.summarize`. When
    ``trajectories_out`` is a dict, each setting's :class:`Trajectories` is stored in it (for plots).
    """
    unknown = [s for s in settings if s not in SETTINGS]
    if unknown:
        raise ValueError(f"unknown settings {unknown}; known: {sorted(SETTINGS)}")
    out = {"num_episodes": int(num_episodes), "seed": int(seed), "definitions": M.DEFINITIONS, "settings": {}}
    for name in settings:
        changes = SETTINGS[name]
        cfg = env_config.replace(**changes) if changes else env_config
        traj = rollout_episodes(cfg, policy, num_episodes, seed=seed)
        out["settings"][name] = {
            "changes": to_jsonable(changes),
            "metrics": M.summarize(traj),
            "normalized_distance": M.normalized_distance(traj),
        }
        if trajectories_out is not None:
            trajectories_out[name] = traj
    return out


def evaluate_run(
    policy,
    env_config: PointToPointConfig,
    run_dir: str | Path,
    num_episodes: int = 4096,
    seed: int = 0,
    training_rows: Sequence[Mapping] | None = None,
    settings: Sequence[str] = tuple(SETTINGS),
    robustness: bool = False,
    robustness_episodes: int = 1024,
    plots: bool = True,
    num_trajectories: int = 16,
    checkpoint: str | Path | None = None,
    verbose: bool = True,
) -> dict:
    """Evaluate and write everything under ``<run_dir>/eval/``; return a compact summary.

    Files: ``metrics.json`` (all of :func:`evaluate_policy`'s results, plus ``figures`` and, with
    ``robustness``, the report's path), ``table.md`` (:func:`format_markdown`), figures
    ``normalized_distance.png``, ``trajectories_<setting>.png``, ``training_reward.png`` and
    ``training_success.png`` (from ``training_rows`` or the run's ``metrics.csv`` when present), and with
    ``robustness`` ``robustness.json``, ``robustness.md`` and ``robustness.png``.

    Returns ``{"eval_dir", "metrics_json", "table", "figures", "settings": {name: headline numbers}}``
    (plus ``"robustness"`` with the minor-disturbance verdict).
    """
    import sys

    run_dir = Path(run_dir)
    out = run_dir / "eval"
    out.mkdir(parents=True, exist_ok=True)
    trajs: dict = {}
    results = evaluate_policy(policy, env_config, num_episodes=num_episodes, seed=seed, settings=settings,
                              trajectories_out=trajs if plots else None)
    if checkpoint is not None:
        results["checkpoint"] = str(checkpoint)
    md = format_markdown(results)
    (out / "table.md").write_text(md)
    if verbose:
        print(md)

    figures: list[Path] = []
    if plots:
        from . import plots as P

        figures.append(P.plot_normalized_distance(
            {name: r["normalized_distance"] for name, r in results["settings"].items()}, out / "normalized_distance.png"))
        for name, traj in trajs.items():
            figures.append(P.plot_trajectories_3d(traj, out / f"trajectories_{name}.png", num=num_trajectories,
                                                  title=f"Sample trajectories: {name}"))
        log = None
        if training_rows:
            log = list(training_rows)
        else:
            try:
                log = P.load_training_log(run_dir / "metrics.csv" if (run_dir / "metrics.csv").is_file() else run_dir)
            except (FileNotFoundError, OSError) as exc:
                if verbose:
                    print(f"no training curves: {exc}", file=sys.stderr)
        if log:
            for fn, fname in ((P.plot_training_curve, "training_reward.png"),
                              (P.plot_success_over_training, "training_success.png")):
                try:
                    figures.append(fn(log, out / fname))
                except ValueError as exc:
                    if verbose:
                        print(f"skipping {fname}: {exc}", file=sys.stderr)
    trajs.clear()
    results["figures"] = [str(f) for f in figures]

    summary = {
        "eval_dir": str(out), "metrics_json": str(out / "metrics.json"), "table": str(out / "table.md"),
        "figures": results["figures"],
        "settings": {
            name: {
                "success_rate": r["metrics"]["success_rate"],
                "crash_rate": r["metrics"]["crash_rate"],
                "final_distance_median": r["metrics"]["final_distance_m"]["median"],
                "final_distance_p95": r["metrics"]["final_distance_m"]["p95"],
                "overshoot_mean": r["metrics"]["overshoot_m"]["mean"],
                "hover_drift_median": r["metrics"]["hover_drift_m"]["median"],
                "path_efficiency_median": r["metrics"]["path_efficiency"]["median"],
            }
            for name, r in results["settings"].items()
        },
    }
    if robustness:
        from .robustness import format_robustness_markdown, robustness_report

        report = robustness_report(policy, env_config, num_episodes=robustness_episodes, seed=seed,
                                   progress=(lambda line: print(line, file=sys.stderr)) if verbose else None)
        write_json(report, out / "robustness.json")
        rmd = format_robustness_markdown(report)
        (out / "robustness.md").write_text(rmd)
        if verbose:
            print(rmd)
        if plots and report["effects"]:
            from . import plots as P

            results["figures"].append(str(P.plot_robustness(report, out / "robustness.png")))
        results["robustness"] = str(out / "robustness.json")
        summary["robustness"] = {"report": str(out / "robustness.json"),
                                 "minor_disturbances": report.get("minor_disturbances"),
                                 "skipped": report["skipped"]}
    write_json(results, out / "metrics.json")
    if verbose:
        print(f"wrote {out / 'metrics.json'}")
    return to_jsonable(summary)


# ------------------------------------------------------------------------------------------ output
def to_jsonable(obj):
    """Tuples → lists, tensors → lists, NaN/inf → None (strict JSON)."""
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, torch.Tensor):
        return to_jsonable(obj.tolist())
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return to_jsonable(dataclasses.asdict(obj))
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_json(obj, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(to_jsonable(obj), indent=2, allow_nan=False))
    return path


def _fmt(x, digits: int = 3) -> str:
    """``digits`` significant digits (so millimetre-level numbers stay visible)."""
    if x is None:
        return "–"
    if isinstance(x, float):
        return f"{x:#.{digits}g}"
    return str(x)


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:.1f} %"


def format_markdown(results: dict) -> str:
    """Markdown tables of :func:`evaluate_policy`'s results: metrics × settings, then reward terms."""
    settings = list(results["settings"])
    ms = {s: results["settings"][s]["metrics"] for s in settings}
    head = "| metric | " + " | ".join(settings) + " |\n|---|" + "---|" * len(settings) + "\n"
    rows = []

    def row(label, fn):
        rows.append(f"| {label} | " + " | ".join(fn(ms[s]) for s in settings) + " |")

    row("episodes", lambda m: str(m["num_episodes"]))
    row("success rate", lambda m: _pct(m["success_rate"]))
    row("reach rate (ever)", lambda m: _pct(m["reach_rate"]))
    row("crash rate", lambda m: _pct(m["crash_rate"]))
    row("time-out rate", lambda m: _pct(m["timeout_rate"]))
    row("time to reach, median (s)", lambda m: _fmt(m["time_to_reach_s"]["median"]))
    row("final distance, median (m)", lambda m: _fmt(m["final_distance_m"]["median"]))
    row("final distance, p95 (m)", lambda m: _fmt(m["final_distance_m"]["p95"]))
    row("overshoot, mean / median / p95 (m)", lambda m: " / ".join(
        _fmt(m["overshoot_m"][k]) for k in ("mean", "median", "p95")))
    row("hover drift RMS, median (m)", lambda m: _fmt(m["hover_drift_m"]["median"]))
    row("steady-state offset, median (m)", lambda m: _fmt(m["steady_state_offset_m"]["median"]))
    row("steady-state body offset, mean (m)", lambda m: "–" if m["steady_state_body_offset_m"]["mean"] is None
        else "(" + ", ".join(f"{v:+.2g}" for v in m["steady_state_body_offset_m"]["mean"]) + ")")
    row("path efficiency, median", lambda m: _fmt(m["path_efficiency"]["median"], 4))
    row("path efficiency, p95", lambda m: _fmt(m["path_efficiency"]["p95"], 4))
    row("smoothness ‖Δa‖ per step, mean", lambda m: _fmt(m["smoothness"]["mean"]))
    text = head + "\n".join(rows) + "\n"

    terms = list(ms[settings[0]]["reward_terms"])
    text += "\n| reward term (per episode; per second) | " + " | ".join(settings) + " |\n|---|" + "---|" * len(
        settings) + "\n"
    for t in terms:
        text += f"| {t} | " + " | ".join(
            f"{ms[s]['reward_terms'][t]['per_episode']:.2f}; {ms[s]['reward_terms'][t]['per_second']:.3f}"
            for s in settings) + " |\n"
    return text
