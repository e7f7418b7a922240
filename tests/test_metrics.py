"""Evaluation metrics on hand-made trajectories with known answers."""

import json
import math

import pytest
import torch

from recipes.evaluate import metrics as M
from recipes.evaluate.evaluate import to_jsonable

DT = 0.02


def _line(a, b, steps):
    """``steps + 1`` points from a to b inclusive, [steps+1, 3]."""
    a, b = torch.tensor(a, dtype=torch.float32), torch.tensor(b, dtype=torch.float32)
    s = torch.linspace(0, 1, steps + 1).unsqueeze(-1)
    return a + s * (b - a)


def _hold(p, steps):
    return torch.tensor(p, dtype=torch.float32).expand(steps, 3).clone()


def _traj(path, goal, **kw):
    """One episode ``path [T+1, 3]`` -> Trajectories with N = 1."""
    return M.Trajectories.build(path.unsqueeze(1), torch.tensor([goal], dtype=torch.float32), DT, **kw)


def _stack(*paths):
    return torch.stack(paths, 1)


def test_overshoot_known_value():
    goal = (1.0, 0.0, 1.0)
    path = torch.cat((_line((0, 0, 1), (1.3, 0, 1), 65), _line((1.3, 0, 1), (1, 0, 1), 30)[1:], _hold(goal, 100)))
    assert M.overshoot(_traj(path, goal)).item() == pytest.approx(0.3, abs=1e-5)


def test_overshoot_zero_without_passing_and_nan_without_entry():
    goal = (1.0, 0.0, 1.0)
    stop = torch.cat((_line((0, 0, 1), goal, 50), _hold(goal, 100)))
    assert M.overshoot(_traj(stop, goal)).item() == pytest.approx(0.0, abs=1e-6)
    never = torch.cat((_line((0, 0, 1), (0.5, 0, 1), 50), _hold((0.5, 0, 1), 100)))
    assert math.isnan(M.overshoot(_traj(never, goal)).item())
    # lateral offset inside the radius does not count as overshoot (only the start->goal direction does)
    side = torch.cat((_line((0, 0, 1), (1.0, 0.15, 1), 50), _hold((1.0, 0.15, 1), 100)))
    assert M.overshoot(_traj(side, goal)).item() == pytest.approx(0.0, abs=1e-6)


def test_hover_drift_sinusoid_rms():
    amp, goal = 0.05, (0.0, 0.0, 1.0)
    t = torch.arange(301, dtype=torch.float32) * DT
    path = torch.zeros(301, 3)
    path[:, 1] = amp * torch.sin(2 * math.pi * 1.0 * t)  # 1 Hz: the final 2 s hold exactly 2 periods
    path[:, 2] = 1.0
    drift = M.hover_drift(_traj(path, goal), window_s=2.0).item()
    assert drift == pytest.approx(amp / math.sqrt(2), rel=1e-3)
    still = _hold(goal, 301)
    assert M.hover_drift(_traj(still, goal)).item() == pytest.approx(0.0, abs=1e-7)
    # the window is the final 2 s only: an early excursion does not count
    early = still.clone()
    early[:100, 0] = 1.0
    assert M.hover_drift(_traj(early, goal)).item() == pytest.approx(0.0, abs=1e-7)


def test_path_efficiency_straight_and_l_shaped():
    goal = (1.0, 1.0, 1.0)
    straight = torch.cat((_line((0, 0, 1), goal, 60), _hold(goal, 100)))
    l_shape = torch.cat((_line((0, 0, 1), (1, 0, 1), 40), _line((1, 0, 1), goal, 40)[1:], _hold(goal, 80)))
    eff = M.path_efficiency(M.Trajectories.build(_stack(straight, l_shape), torch.tensor([goal, goal]), DT))
    assert eff[0].item() == pytest.approx(1.0, abs=1e-5)
    assert eff[1].item() == pytest.approx(math.sqrt(2), rel=1e-5)
    # stopping short inside the radius: the straight remainder closes the path, still exactly 1
    short = torch.cat((_line((0, 0, 1), (0.9, 0.9, 1), 60), _hold((0.9, 0.9, 1), 80)))
    assert M.path_efficiency(_traj(short, goal)).item() == pytest.approx(1.0, abs=1e-5)


def test_crash_inside_goal_is_failure():
    goal = (0.0, 0.0, 1.0)
    path = _hold(goal, 201)
    traj = _traj(path, goal, terminated=torch.tensor([True]))
    assert traj.goal_radius == 0.2
    assert not M.success(traj).item()
    assert M.reached(traj).item()  # it did reach the goal condition before crashing
    s = M.summarize(traj)
    assert s["success_rate"] == 0.0 and s["crash_rate"] == 1.0 and s["timeout_rate"] == 0.0
    ok = _traj(path, goal)
    assert M.success(ok).item() and M.summarize(ok)["timeout_rate"] == 1.0


@pytest.mark.parametrize("where, succeeds", [(50, True), (49, False), (0, False)])
def test_success_requires_the_whole_final_second(where, succeeds):
    """A 1-state excursion ``where`` states before the end; the final second is the last 50 states."""
    goal, T = (0.0, 0.0, 1.0), 200
    path = _hold(goal, T + 1)
    path[T - where, 0] = 0.3  # out of the radius for one state
    speed = torch.zeros(T + 1, 1)
    assert bool(M.success(_traj(path, goal, speed=speed)).item()) is succeeds
    # the speed condition counts too
    speed2 = torch.zeros(T + 1, 1)
    speed2[T - where] = 0.2
    assert bool(M.success(_traj(_hold(goal, T + 1), goal, speed=speed2)).item()) is succeeds


def test_success_needs_at_least_the_hold_time():
    goal = (0.0, 0.0, 1.0)
    assert not M.success(_traj(_hold(goal, 30), goal)).item()  # 29 steps < 50
    assert M.success(_traj(_hold(goal, 51), goal)).item()


def test_reach_time_final_distance_and_masking_after_done():
    goal = (1.0, 0.0, 1.0)
    path = torch.cat((_line((0, 0, 1), goal, 50), _hold(goal, 150)))  # stops at state 50, speed 0 from 51
    crashed = torch.cat((_line((0, 0, 1), (0, 0, 0.05), 20), _hold((5.0, 5.0, 5.0), 180)))  # garbage after L=20
    traj = M.Trajectories.build(_stack(path, crashed), torch.tensor([goal, goal]), DT,
                                episode_length=torch.tensor([199, 20]), terminated=torch.tensor([False, True]))
    tr = M.time_to_reach(traj)
    assert tr[0].item() == pytest.approx(51 * DT)
    assert math.isnan(tr[1].item())
    fd = M.final_distance(traj)
    assert fd[0].item() == pytest.approx(0.0, abs=1e-6)
    assert fd[1].item() == pytest.approx(math.hypot(1.0, 0.95), rel=1e-5)  # at the crash, not later
    s = M.summarize(traj)
    assert s["success_rate"] == 0.5 and s["reach_rate"] == 0.5 and s["crash_rate"] == 0.5
    assert s["hover_drift_m"]["count"] == 1 and s["steady_state_offset_m"]["count"] == 1


def test_steady_state_offset_and_body_vector():
    goal = (0.0, 0.0, 1.0)
    off = torch.tensor([0.05, 0.0, -0.02])
    path = _hold(goal, 101) + off
    body = off.expand(101, 1, 3).clone()
    dist, vec = M.steady_state_offset(_traj(path, goal, body_offset=body))
    assert dist.item() == pytest.approx(off.norm().item(), rel=1e-5)
    assert torch.allclose(vec[0], off, atol=1e-6)
    s = M.summarize(_traj(path, goal, body_offset=body))
    assert s["steady_state_body_offset_m"]["mean"] == pytest.approx(off.tolist(), abs=1e-6)


def test_smoothness():
    T = 100
    a = torch.zeros(T, 2, 4)
    a[::2, 1, 0] = 0.5
    a[1::2, 1, 0] = -0.5  # alternates: |Δa| = 1 every step
    path = _stack(_hold((0, 0, 1), T + 1), _hold((0, 0, 1), T + 1))
    sm = M.smoothness(M.Trajectories.build(path, torch.tensor([[0, 0, 1.0]] * 2), DT, action=a))
    assert sm[0].item() == pytest.approx(0.0)
    assert sm[1].item() == pytest.approx(1.0)


def test_reward_components_sum_over_first_episode_only():
    T, n = 100, 2
    terms = torch.zeros(T, n, 4)
    terms[:, :, 2] = 0.3
    terms[:, :, 0] = -0.01
    path = _stack(_hold((0, 0, 1), T + 1), _hold((0, 0, 1), T + 1))
    traj = M.Trajectories.build(path, torch.tensor([[1, 0, 1.0]] * 2), DT, reward_terms=terms,
                                episode_length=torch.tensor([100, 50]))
    table = M.reward_components(traj)
    assert list(table) == ["lin_vel", "ang_vel", "distance_to_goal", "goal_reached", "total"]
    assert table["distance_to_goal"]["per_episode"] == pytest.approx((30 + 15) / 2, rel=1e-5)
    assert table["lin_vel"]["per_episode"] == pytest.approx(-0.75, rel=1e-5)
    assert table["total"]["per_episode"] == pytest.approx((29 + 14.5) / 2, rel=1e-5)
    assert table["distance_to_goal"]["per_second"] == pytest.approx(0.3 / DT, rel=1e-5)


def test_normalized_distance_curve():
    goal = (2.0, 0.0, 1.0)
    a = torch.cat((_line((0, 0, 1), goal, 100),))
    b = torch.cat((_line((1, 0, 1), goal, 100),))
    traj = M.Trajectories.build(_stack(a, b), torch.tensor([goal, goal]), DT,
                                episode_length=torch.tensor([100, 40]))
    nd = M.normalized_distance(traj)
    assert len(nd["mean"]) == 101 and nd["time"][50] == pytest.approx(1.0)
    assert nd["mean"][0] == pytest.approx(1.0)
    assert nd["mean"][20] == pytest.approx(0.8, abs=1e-5)  # both at 80 % of their start distance
    assert nd["count"][40] == 2 and nd["count"][41] == 1  # the second episode ended at step 40
    assert nd["mean"][100] == pytest.approx(0.0, abs=1e-6)
    assert nd["p10"][20] <= nd["mean"][20] <= nd["p90"][20]


def test_summary_is_strict_json():
    goal = (1.0, 0.0, 1.0)
    never = _hold((0, 0, 1), 101)
    s = M.summarize(_traj(never, goal, terminated=torch.tensor([True])))
    assert s["overshoot_m"]["count"] == 0 and s["overshoot_m"]["mean"] is None
    json.dumps(to_jsonable(s), allow_nan=False)
    assert set(M.DEFINITIONS) >= {k for k in s if k != "num_episodes"}


def test_shape_validation_and_select():
    with pytest.raises(ValueError):
        M.Trajectories.build(torch.zeros(10, 2, 3), torch.zeros(2, 3), DT, action=torch.zeros(10, 2, 4))
    traj = M.Trajectories.build(torch.zeros(11, 3, 3), torch.ones(3, 3), DT)
    sub = traj.select([0, 2])
    assert sub.num_episodes == 2 and sub.position.shape == (11, 2, 3) and sub.episode_length.shape == (2,)
