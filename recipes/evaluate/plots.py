"""Figures of the evaluation (matplotlib, Agg backend, PNG). Each function takes data and returns the
path it saved.

* :func:`plot_training_curve` — mean reward per step vs environment steps (the paper's Figure 1), or any
  other logged column (e.g. ``train/success_rate``), from a list of dicts or a CSV file.
* :func:`plot_normalized_distance` — normalised distance to the goal ``d(t)/d(0)`` over the episode,
  mean and 10–90 % band (Figure 2), one line per evaluation setting.
* :func:`plot_trajectories_3d` — sample 3-D trajectories with start (circle) and goal (star) markers.
* :func:`plot_robustness` — success rate vs effect strength, one panel per effect.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = [
    "load_training_log",
    "plot_training_curve",
    "plot_success_over_training",
    "plot_normalized_distance",
    "plot_trajectories_3d",
    "plot_robustness",
]


def _to_float(v):
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def load_training_log(source) -> list[dict]:
    """Training metrics as a list of dicts.

    ``source`` may be a list of dicts (returned as is); a CSV file with a header row (e.g. columns
    ``frames, train/reward_per_step, train/success_rate``); or a directory: the first ``*.csv`` with a
    ``frames`` column found under it, else TorchRL ``CSVLogger`` output (``scalars/<name>.csv`` files of
    ``step,value`` rows, merged by step, the step taken as ``frames``).
    """
    if isinstance(source, (list, tuple)):
        return list(source)
    path = Path(source)
    if path.is_file():
        with path.open(newline="") as f:
            return [dict(r) for r in csv.DictReader(f)]
    if not path.is_dir():
        raise FileNotFoundError(f"no training log at {path}")
    for csv_path in sorted(path.rglob("*.csv")):
        if "scalars" in csv_path.parts or "eval" in csv_path.relative_to(path).parts:
            continue
        with csv_path.open(newline="") as f:
            header = next(csv.reader(f), [])
        if "frames" in header:
            return load_training_log(csv_path)
    merged: dict[float, dict] = {}
    for scalars in sorted(path.rglob("scalars")):
        if not scalars.is_dir():
            continue
        for csv_path in sorted(scalars.rglob("*.csv")):
            name = csv_path.relative_to(scalars).with_suffix("").as_posix()
            with csv_path.open(newline="") as f:
                for row in csv.reader(f):
                    if len(row) >= 2 and _to_float(row[0]) is not None:
                        step = _to_float(row[0])
                        merged.setdefault(step, {"frames": step})[name] = row[1]
        if merged:
            break
    if not merged:
        raise FileNotFoundError(f"no training CSV with a 'frames' column under {path}")
    return [merged[k] for k in sorted(merged)]


def _series(records: Sequence[Mapping], x: str, y: str):
    xs, ys = [], []
    for r in records:
        a, b = _to_float(r.get(x)), _to_float(r.get(y))
        if a is not None and b is not None:
            xs.append(a)
            ys.append(b)
    return xs, ys


def plot_training_curve(source, path, y: str | Sequence[str] = "train/reward_per_step", x: str = "frames",
                        ylabel: str | None = None, title: str | None = None) -> Path:
    """Line plot of column(s) ``y`` vs ``x`` (default: mean reward per step vs env steps, Figure 1).
    Rows where a column is empty or non-numeric are skipped; columns with no data are left out."""
    records = load_training_log(source)
    ys = [y] if isinstance(y, str) else list(y)
    fig, ax = plt.subplots(figsize=(6, 4))
    drawn = 0
    for col in ys:
        xs, vals = _series(records, x, col)
        if xs:
            ax.plot(xs, vals, lw=1.5, marker="o" if len(xs) < 20 else None, ms=3, label=col)
            drawn += 1
    if not drawn:
        plt.close(fig)
        raise ValueError(f"no rows with numeric {x!r} and any of {ys} in the training log")
    ax.set_xlabel("environment steps" if x == "frames" else x)
    ax.set_ylabel(ylabel or ys[0])
    ax.set_title(title or "Reward curve during training")
    if len(ys) > 1:
        ax.legend()
    ax.grid(alpha=0.3)
    return _save(fig, path)


def plot_success_over_training(source, path, y: Sequence[str] = ("train/success_rate", "eval/success_rate"),
                               x: str = "frames") -> Path:
    """Goal completion rate over training: the training batches' rate and, where logged, the deterministic
    in-training evaluation's."""
    return plot_training_curve(source, path, y=y, x=x, ylabel="success rate", title="Success rate during training")


def plot_normalized_distance(curves: Mapping[str, Mapping] | Mapping, path, title: str | None = None) -> Path:
    """``d(t)/d(0)``: mean line and 10–90 % band per setting (Figure 2).

    ``curves`` is one :func:`metrics.normalized_distance` dict (keys ``time, mean, p10, p90``) or a
    mapping of setting name → such a dict.
    """
    if "mean" in curves and "time" in curves:
        curves = {"": curves}
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, c in curves.items():
        t = c["time"]
        mean = [math.nan if v is None else v for v in c["mean"]]
        line, = ax.plot(t, mean, lw=1.5, label=name or "mean")
        if "p10" in c and "p90" in c:
            lo = [math.nan if v is None else v for v in c["p10"]]
            hi = [math.nan if v is None else v for v in c["p90"]]
            ax.fill_between(t, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
    ax.set_xlabel("time in episode (s)")
    ax.set_ylabel("normalised distance to goal d(t)/d(0)")
    ax.set_title(title or "Normalised distance to goal (mean, 10–90 % band)")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)


def plot_trajectories_3d(traj, path, num: int = 16, title: str | None = None) -> Path:
    """3-D paths of the first ``num`` episodes of a :class:`Trajectories` (first episode only), with the
    start (circle) and the initial goal (star) of each; crashed episodes dashed."""
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    n = min(num, traj.num_episodes)
    for i in range(n):
        length = int(traj.episode_length[i])
        p = traj.position[: length + 1, i].numpy()
        g = traj.goal[0, i].numpy()
        crashed = bool(traj.terminated[i])
        line, = ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=1.0, ls="--" if crashed else "-")
        ax.scatter([p[0, 0]], [p[0, 1]], [p[0, 2]], marker="o", s=18, color=line.get_color())
        ax.scatter([g[0]], [g[1]], [g[2]], marker="*", s=60, color=line.get_color(), edgecolors="k", linewidths=0.4)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(title or f"Sample trajectories (o start, * goal; {n} episodes)")
    return _save(fig, path)


def plot_robustness(report: Mapping, path) -> Path:
    """Success rate vs strength, one panel per swept effect, with the 90 % line."""
    effects = report["effects"]
    names = list(effects)
    if not names:
        raise ValueError("robustness report has no effects")
    cols = min(3, len(names))
    rows = math.ceil(len(names) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3.2 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names):
        e = effects[name]
        xs = [p["strength"] for p in e["points"]]
        ys = [p["success_rate"] for p in e["points"]]
        ax.plot(xs, ys, marker="o")
        ax.axhline(0.9, color="gray", ls=":", lw=1)
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(name)
        ax.set_xlabel(e.get("unit", "strength"))
        ax.set_ylabel("success rate")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(names):]:
        ax.set_visible(False)
    fig.suptitle("Success rate vs disturbance strength (one effect at a time)")
    return _save(fig, path)


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
