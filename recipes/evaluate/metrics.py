"""Evaluation metrics of point-to-point flights, as pure functions of :class:`Trajectories`.

The paper claims smooth deceleration without overshoot, stable hover with minimal drift, near-optimal
paths and > 90 % success, but defines none of them numerically. This module gives each claim one precise
definition so it can be measured and compared.

Time indexing
-------------
A :class:`Trajectories` holds ``N`` episodes (one per env) on a common time grid of policy steps of
``dt`` seconds. *State* arrays have ``T + 1`` rows: row ``k`` is the state after ``k`` policy steps
(row 0 is the reset state, time ``k·dt``). *Transition* arrays (``action``, ``reward_terms``) have ``T``
rows: row ``k`` is the action taken in state ``k`` and the reward it earned on reaching state ``k + 1``.
Episode ``i`` lasts ``L_i = episode_length[i]`` steps (its first ``done``): states ``0..L_i`` and
transitions ``0..L_i-1`` are valid, everything after is ignored (only the first episode of each env counts).

Definitions (``d_k = |goal_k - p_k|`` world-frame distance, ``s_k = |v_k|`` speed, which equals the
body-frame velocity norm ``|v_b|``; ``r = goal_radius = 0.2 m``, ``s* = goal_speed = 0.1 m/s``)
----------------------------------------------------------------------------------------------------
* **goal condition** at state ``k``: ``d_k < r and s_k < s*`` (the reward's goal-reached indicator).
* **success**: the episode was not *terminated* (no crash / fly-away; a time-out is fine), it lasted at
  least ``hold_s`` (1 s), and the goal condition holds at **every** state of the final ``hold_s``: the
  ``n = round(hold_s / dt)`` states ``k = L-n+1 .. L``. A crash is a failure even if it happened inside
  the goal region.
* **reached**: the goal condition holds at some valid state (a later crash does not undo it).
  **time to reach**: ``k_first · dt`` (s) of the first such state, among episodes that reach.
* **final distance**: ``d_L`` (at the last valid state, i.e. at the crash for crashed episodes),
  reported as median and 95th percentile over all episodes. **crash rate**: fraction *terminated*;
  **time-out rate**: fraction *truncated*.
* **overshoot**: with ``u = (goal_0 - p_0) / |goal_0 - p_0|`` the start→goal direction and ``k_e`` the
  first state with ``d_k < r`` (radius only), ``max(0, max_{k >= k_e} (p_k - goal_k)·u)`` (m) over the
  valid states that still have the initial goal: how far the drone went past the goal plane. Defined
  (not NaN) only for episodes that enter the radius.
* **hover drift**: over the final ``drift_s`` (2 s, ``m = round(drift_s/dt)`` states), the RMS position
  error about the window's mean position, ``sqrt(mean_k |p_k - mean(p)|²)`` (m). A sinusoid of amplitude
  ``A`` gives ``A/√2``. Defined for episodes that were not terminated and lasted ``>= drift_s``.
* **steady-state offset**: mean of ``d_k`` over the final ``hold_s`` (m), and the mean body-frame offset
  vector ``mean_k R(q_k)^T (p_k - goal_k)`` over the same window (a deterministic policy tends to settle at
  the same body-frame offset for every goal). Defined for non-terminated episodes lasting ``>= hold_s``.
* **path efficiency**: ``(Σ_{k<k_r} |p_{k+1} - p_k| + |goal_0 - p_{k_r}|) / |goal_0 - p_0|`` with ``k_r``
  the first state meeting the goal condition: the flown path up to the first reach, closed by the straight
  remainder to the goal, over the straight start→goal line. ``>= 1`` by the triangle inequality, 1 for a
  straight flight; among episodes that reach. (Defined for the first goal; with goal shifts it measures
  the path to the first goal only.)
* **smoothness**: per episode, the mean over valid steps ``k = 1..L-1`` of ``‖a_k - a_{k-1}‖₂`` (the L2
  norm of the change of the 4-dim action, clamped to [-1, 1], between consecutive policy steps).
* **reward components**: per term, the episode sum of its per-step contribution (already × ``dt``) over
  the valid transitions, averaged over episodes; plus the total. Also given per second (sum / duration).
* **normalised distance**: ``d_k / d_0`` per time step, mean and 10/90 % percentiles over the episodes
  still running at ``k`` (Figure 2 of the paper).

Aggregates over episodes ignore undefined (NaN) entries and report how many episodes they cover.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Sequence

import torch

__all__ = [
    "Trajectories",
    "goal_condition",
    "success",
    "reached",
    "time_to_reach",
    "final_distance",
    "overshoot",
    "hover_drift",
    "steady_state_offset",
    "path_efficiency",
    "smoothness",
    "reward_components",
    "normalized_distance",
    "stats",
    "summarize",
    "DEFINITIONS",
]

DEFAULT_TERM_NAMES = ("lin_vel", "ang_vel", "distance_to_goal", "goal_reached")


@dataclass
class Trajectories:
    """One first episode per env on a common grid (see the module docstring for indexing).

    Attributes:
        position: ``[T+1, N, 3]`` world position, m.
        goal: ``[T+1, N, 3]`` goal in effect at each state (goals may shift), m.
        speed: ``[T+1, N]`` speed ``|v|`` = body-frame velocity norm, m/s.
        body_offset: ``[T+1, N, 3]`` ``R(q)^T (p - goal)``, the drone's offset from the goal in its body frame, m.
        action: ``[T, N, 4]`` commanded action, clamped to [-1, 1].
        reward_terms: ``[T, N, K]`` per-step reward terms (× dt), in ``reward_term_names`` order.
        episode_length: ``[N]`` steps of the first episode (its first done), ``1..T``.
        terminated / truncated: ``[N]`` how the first episode ended.
        dt: policy period, s.
        goal_radius / goal_speed: the goal condition's thresholds, m and m/s.
    """

    position: torch.Tensor
    goal: torch.Tensor
    speed: torch.Tensor
    body_offset: torch.Tensor
    action: torch.Tensor
    reward_terms: torch.Tensor
    episode_length: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor
    dt: float
    reward_term_names: tuple[str, ...] = DEFAULT_TERM_NAMES
    goal_radius: float = 0.2
    goal_speed: float = 0.1

    def __post_init__(self) -> None:
        t1, n = self.position.shape[:2]
        if self.position.shape != (t1, n, 3) or self.goal.shape != (t1, n, 3):
            raise ValueError("position and goal must be [T+1, N, 3]")
        if self.speed.shape != (t1, n) or self.body_offset.shape != (t1, n, 3):
            raise ValueError("speed must be [T+1, N] and body_offset [T+1, N, 3]")
        if self.action.shape[:2] != (t1 - 1, n) or self.reward_terms.shape[:2] != (t1 - 1, n):
            raise ValueError("action and reward_terms must be [T, N, ...] with T = position rows - 1")
        if self.episode_length.shape != (n,) or self.terminated.shape != (n,) or self.truncated.shape != (n,):
            raise ValueError("episode_length, terminated and truncated must be [N]")
        if self.reward_terms.shape[-1] != len(self.reward_term_names):
            raise ValueError("reward_terms' last dim must match reward_term_names")

    # ---- construction helpers --------------------------------------------------------------
    @classmethod
    def build(
        cls,
        position: torch.Tensor,
        goal: torch.Tensor,
        dt: float,
        *,
        speed: torch.Tensor | None = None,
        body_offset: torch.Tensor | None = None,
        action: torch.Tensor | None = None,
        reward_terms: torch.Tensor | None = None,
        episode_length: torch.Tensor | None = None,
        terminated: torch.Tensor | None = None,
        truncated: torch.Tensor | None = None,
        **kwargs,
    ) -> "Trajectories":
        """Hand-made trajectories with sensible defaults (tests, external data).

        ``goal`` may be ``[N, 3]`` (constant). ``speed`` defaults to the backward finite difference of
        ``position`` (row 0 copies row 1); ``body_offset`` to ``position - goal`` (level, zero yaw);
        ``action`` and ``reward_terms`` to zeros; ``episode_length`` to ``T`` (the full grid);
        ``terminated`` to False; ``truncated`` to ``not terminated``.
        """
        position = torch.as_tensor(position, dtype=torch.float32)
        t1, n = position.shape[:2]
        goal = torch.as_tensor(goal, dtype=torch.float32)
        if goal.dim() == 2:
            goal = goal.unsqueeze(0).expand(t1, n, 3).clone()
        if speed is None:
            v = torch.linalg.vector_norm(position[1:] - position[:-1], dim=-1) / dt
            speed = torch.cat((v[:1], v), 0) if t1 > 1 else torch.zeros(t1, n)
        if body_offset is None:
            body_offset = position - goal
        names = kwargs.get("reward_term_names", DEFAULT_TERM_NAMES)
        if action is None:
            action = torch.zeros(t1 - 1, n, 4)
        if reward_terms is None:
            reward_terms = torch.zeros(t1 - 1, n, len(names))
        if episode_length is None:
            episode_length = torch.full((n,), t1 - 1, dtype=torch.long)
        if terminated is None:
            terminated = torch.zeros(n, dtype=torch.bool)
        if truncated is None:
            truncated = ~torch.as_tensor(terminated, dtype=torch.bool)
        return cls(position, goal, torch.as_tensor(speed, dtype=torch.float32),
                   torch.as_tensor(body_offset, dtype=torch.float32), torch.as_tensor(action, dtype=torch.float32),
                   torch.as_tensor(reward_terms, dtype=torch.float32),
                   torch.as_tensor(episode_length, dtype=torch.long), torch.as_tensor(terminated, dtype=torch.bool),
                   torch.as_tensor(truncated, dtype=torch.bool), float(dt), **kwargs)

    def select(self, index) -> "Trajectories":
        """The episodes ``index`` (int list, slice or bool mask over N)."""
        if isinstance(index, torch.Tensor) and index.dtype == torch.bool:
            index = index.nonzero().squeeze(-1)
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, torch.Tensor):
                out[f.name] = v[index] if v.dim() == 1 else v[:, index]
        return replace(self, **out)

    # ---- derived -----------------------------------------------------------------------------
    @property
    def num_episodes(self) -> int:
        return self.position.shape[1]

    @property
    def num_steps(self) -> int:
        """``T``, the number of policy steps on the grid."""
        return self.position.shape[0] - 1

    @property
    def distance(self) -> torch.Tensor:
        """``[T+1, N]`` world-frame distance to the goal in effect, m."""
        return torch.linalg.vector_norm(self.goal - self.position, dim=-1)

    @property
    def state_index(self) -> torch.Tensor:
        return torch.arange(self.num_steps + 1, device=self.position.device).unsqueeze(-1)

    @property
    def state_mask(self) -> torch.Tensor:
        """``[T+1, N]`` valid states ``k <= L``."""
        return self.state_index <= self.episode_length.unsqueeze(0)

    @property
    def step_mask(self) -> torch.Tensor:
        """``[T, N]`` valid transitions ``k < L``."""
        return self.state_index[:-1] < self.episode_length.unsqueeze(0)

    def final_window(self, seconds: float) -> tuple[torch.Tensor, torch.Tensor]:
        """``(mask [T+1, N], complete [N])``: the last ``n = round(seconds/dt)`` valid states
        ``k = L-n+1..L``, and whether the episode lasted at least ``n`` steps."""
        n = max(1, int(round(seconds / self.dt)))
        k, length = self.state_index, self.episode_length.unsqueeze(0)
        return (k > length - n) & (k <= length), self.episode_length >= n


# ---------------------------------------------------------------------------------------------------
def _first_true(mask: torch.Tensor) -> torch.Tensor:
    """``[N]`` first row index where ``mask [T+1, N]`` is True, ``-1`` where never."""
    any_ = mask.any(0)
    first = mask.to(torch.int8).argmax(0)
    return torch.where(any_, first, torch.full_like(first, -1))


def _nan_where(ok: torch.Tensor, value: torch.Tensor) -> torch.Tensor:
    return torch.where(ok, value, torch.full_like(value, math.nan))


def _masked_mean(x: torch.Tensor, mask: torch.Tensor, dim: int = 0) -> torch.Tensor:
    m = mask.to(x.dtype)
    while m.dim() < x.dim():
        m = m.unsqueeze(-1)
    return (x * m).sum(dim) / m.sum(dim).clamp_min(1.0)


def goal_condition(traj: Trajectories) -> torch.Tensor:
    """``[T+1, N]`` bool: ``d < goal_radius and speed < goal_speed`` at a valid state."""
    return (traj.distance < traj.goal_radius) & (traj.speed < traj.goal_speed) & traj.state_mask


def success(traj: Trajectories, hold_s: float = 1.0) -> torch.Tensor:
    """``[N]`` bool: not terminated, lasted ``>= hold_s``, goal condition at every state of the final ``hold_s``."""
    window, complete = traj.final_window(hold_s)
    held = (goal_condition(traj) | ~window).all(0)
    return held & complete & ~traj.terminated


def reached(traj: Trajectories) -> torch.Tensor:
    """``[N]`` bool: the goal condition held at some valid state."""
    return goal_condition(traj).any(0)


def time_to_reach(traj: Trajectories) -> torch.Tensor:
    """``[N]`` time of the first state meeting the goal condition, s (NaN if never)."""
    first = _first_true(goal_condition(traj))
    return _nan_where(first >= 0, first.to(torch.float32) * traj.dt)


def final_distance(traj: Trajectories) -> torch.Tensor:
    """``[N]`` distance to the goal at the last valid state ``L``, m."""
    return traj.distance.gather(0, traj.episode_length.view(1, -1)).squeeze(0)


def overshoot(traj: Trajectories) -> torch.Tensor:
    """``[N]`` overshoot past the goal along the start→goal direction after the first radius entry, m
    (0 if none; NaN if the radius is never entered)."""
    d, valid = traj.distance, traj.state_mask
    entry = _first_true((d < traj.goal_radius) & valid)
    g0, p0 = traj.goal[0], traj.position[0]
    u = (g0 - p0) / torch.linalg.vector_norm(g0 - p0, dim=-1, keepdim=True).clamp_min(1e-9)
    beyond = ((traj.position - traj.goal) * u.unsqueeze(0)).sum(-1)  # [T+1, N]
    same_goal = (traj.goal == g0.unsqueeze(0)).all(-1)
    after = (traj.state_index >= entry.unsqueeze(0)) & valid & same_goal & (entry >= 0).unsqueeze(0)
    value = torch.where(after, beyond, torch.zeros_like(beyond)).amax(0).clamp_min(0.0)
    return _nan_where(entry >= 0, value)


def hover_drift(traj: Trajectories, window_s: float = 2.0) -> torch.Tensor:
    """``[N]`` RMS position error about the mean position over the final ``window_s``, m
    (NaN for terminated or shorter episodes)."""
    window, complete = traj.final_window(window_s)
    mean = _masked_mean(traj.position, window)  # [N, 3]
    err2 = ((traj.position - mean.unsqueeze(0)) ** 2).sum(-1)
    rms = _masked_mean(err2, window).sqrt()
    return _nan_where(complete & ~traj.terminated, rms)


def steady_state_offset(traj: Trajectories, window_s: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
    """``([N] mean distance, [N, 3] mean body-frame offset R^T (p - goal))`` over the final ``window_s``
    (NaN for terminated or shorter episodes)."""
    window, complete = traj.final_window(window_s)
    ok = complete & ~traj.terminated
    dist = _nan_where(ok, _masked_mean(traj.distance, window))
    vec = _nan_where(ok.unsqueeze(-1), _masked_mean(traj.body_offset, window))
    return dist, vec


def path_efficiency(traj: Trajectories) -> torch.Tensor:
    """``[N]`` (path length to the first reach + remaining straight distance) / start→goal distance
    (``>= 1``; NaN if never reached)."""
    first = _first_true(goal_condition(traj))
    seg = torch.linalg.vector_norm(traj.position[1:] - traj.position[:-1], dim=-1)  # [T, N]
    before = traj.state_index[:-1] < first.unsqueeze(0)
    length = (seg * before).sum(0)
    g0, p0 = traj.goal[0], traj.position[0]
    at = traj.position.gather(0, first.clamp_min(0).view(1, -1, 1).expand(1, -1, 3)).squeeze(0)
    rest = torch.linalg.vector_norm(g0 - at, dim=-1)
    straight = torch.linalg.vector_norm(g0 - p0, dim=-1).clamp_min(1e-9)
    return _nan_where(first >= 0, (length + rest) / straight)


def smoothness(traj: Trajectories) -> torch.Tensor:
    """``[N]`` mean ``‖a_k - a_{k-1}‖₂`` over valid steps ``1..L-1`` (NaN if ``L < 2``)."""
    a = traj.action.clamp(-1.0, 1.0)
    delta = torch.linalg.vector_norm(a[1:] - a[:-1], dim=-1)  # [T-1, N], row j is step j+1
    mask = traj.step_mask[1:]
    return _nan_where(mask.any(0), _masked_mean(delta, mask))


def reward_components(traj: Trajectories) -> dict[str, dict[str, float]]:
    """Per term (and ``"total"``): mean over episodes of the episode sum (``per_episode``) and of the
    episode sum divided by the episode duration in s (``per_second``, Isaac Lab's ``Episode_Reward``)."""
    sums = (traj.reward_terms * traj.step_mask.unsqueeze(-1)).sum(0)  # [N, K]
    sums = torch.cat((sums, sums.sum(-1, keepdim=True)), -1)
    duration = traj.episode_length.to(torch.float32).clamp_min(1) * traj.dt
    names = (*traj.reward_term_names, "total")
    return {
        name: {"per_episode": float(sums[:, j].mean()), "per_second": float((sums[:, j] / duration).mean())}
        for j, name in enumerate(names)
    }


def normalized_distance(traj: Trajectories, quantiles: Sequence[float] = (0.1, 0.9)) -> dict[str, list]:
    """``d_k / d_0`` per state ``k``: ``time`` (s), ``mean``, ``p10``/``p90`` (for the default quantiles)
    and ``count`` over the episodes still valid at ``k`` (NaN where none)."""
    d = traj.distance
    ratio = _nan_where(traj.state_mask, d / d[0:1].clamp_min(1e-9))
    count = traj.state_mask.sum(1)
    mean = torch.nanmean(ratio, dim=1)
    out = {"time": [k * traj.dt for k in range(traj.num_steps + 1)], "mean": mean.tolist()}
    for q in quantiles:
        out[f"p{int(round(q * 100))}"] = torch.nanquantile(ratio, q, dim=1).tolist()
    out["count"] = count.tolist()
    return out


# ---------------------------------------------------------------------------------------------------
def stats(x: torch.Tensor) -> dict[str, float | int | None]:
    """Mean, median, 95th percentile and count of the finite entries of ``x`` (None when empty)."""
    x = x.flatten().to(torch.float32)
    x = x[torch.isfinite(x)]
    if x.numel() == 0:
        return {"mean": None, "median": None, "p95": None, "count": 0}
    return {"mean": float(x.mean()), "median": float(x.median()), "p95": float(torch.quantile(x, 0.95)),
            "count": int(x.numel())}


def _rate(mask: torch.Tensor) -> float:
    return float(mask.to(torch.float32).mean())


def summarize(traj: Trajectories, hold_s: float = 1.0, drift_s: float = 2.0) -> dict:
    """All metrics of the module docstring as a JSON-ready dict."""
    succ = success(traj, hold_s)
    fd = final_distance(traj)
    ss_dist, ss_vec = steady_state_offset(traj, hold_s)
    ok = torch.isfinite(ss_vec).all(-1)
    vec = ss_vec[ok]
    return {
        "num_episodes": traj.num_episodes,
        "success_rate": _rate(succ),
        "reach_rate": _rate(reached(traj)),
        "time_to_reach_s": stats(time_to_reach(traj)),
        "crash_rate": _rate(traj.terminated),
        "timeout_rate": _rate(traj.truncated),
        "final_distance_m": stats(fd),
        "overshoot_m": stats(overshoot(traj)),
        "hover_drift_m": stats(hover_drift(traj, drift_s)),
        "steady_state_offset_m": stats(ss_dist),
        "steady_state_body_offset_m": {
            "mean": vec.mean(0).tolist() if len(vec) else None,
            "std": vec.std(0, unbiased=False).tolist() if len(vec) else None,
            "count": int(len(vec)),
        },
        "path_efficiency": stats(path_efficiency(traj)),
        "smoothness": stats(smoothness(traj)),
        "reward_terms": reward_components(traj),
    }


DEFINITIONS = {
    "success_rate": "fraction of episodes not terminated whose goal condition (d < goal_radius and |v_b| < "
                    "goal_speed) holds at every one of the last round(1 s/dt) states",
    "reach_rate": "fraction of episodes meeting the goal condition at some state before their first done",
    "time_to_reach_s": "time of the first state meeting the goal condition, among episodes that reach (s)",
    "crash_rate": "fraction of episodes terminated (z < min_height or z > max_height)",
    "timeout_rate": "fraction of episodes truncated at the time limit",
    "final_distance_m": "distance to the goal at the last state of the episode (m), all episodes",
    "overshoot_m": "max(0, max over states after the first entry into the goal radius of (p - goal)·u), "
                   "u the unit start->goal direction (m), among episodes entering the radius",
    "hover_drift_m": "RMS of |p - mean(p)| over the final 2 s (m), non-terminated episodes",
    "steady_state_offset_m": "mean distance to the goal over the final 1 s (m), non-terminated episodes",
    "steady_state_body_offset_m": "mean over the final 1 s of R(q)^T (p - goal), then mean/std over "
                                  "non-terminated episodes (m, body x/y/z)",
    "path_efficiency": "(path length until the first goal-condition state + its straight distance to the goal) "
                       "/ start->goal distance (>= 1), among episodes that reach",
    "smoothness": "mean over steps of the L2 norm of the change of the clamped 4-dim action between "
                  "consecutive policy steps, per episode",
    "reward_terms": "per term: mean over episodes of the episode sum of the per-step term (already x dt); "
                    "per_second divides each episode's sum by its duration",
    "normalized_distance": "d(t)/d(0) per policy step: mean and 10/90 % quantiles over episodes still running",
}
