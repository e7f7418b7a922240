"""Physical effects of the point-to-point env (``EffectsConfig``, goal shifts, waypoints).

Every effect is off by default; each test switches one on and checks it against the physics it claims,
reading the motion of a drone put in a chosen state with ``env.set_state`` and stepped once.
"""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict

from torchquad import dynamics
from torchquad.airframe import crazyflie2
from torchquad.envs import EffectsConfig, PointToPointConfig, PointToPointEnv
from torchquad.frames import quat_apply_inverse

AF = crazyflie2()
M, G = AF.mass, 9.81
IXX, IYY, IZZ = (AF.inertia[i][i] for i in range(3))
HOVER_A0 = 2.0 / AF.thrust_to_weight - 1.0


def make_env(n: int = 4, seed: int = 0, effects: dict | EffectsConfig | None = None, **overrides) -> PointToPointEnv:
    if isinstance(effects, dict):
        effects = EffectsConfig(**effects)
    if effects is not None:
        overrides["effects"] = effects
    return PointToPointEnv(num_envs=n, seed=seed, stagger_first_episode=False, **overrides)


def action(n: int, a0: float = HOVER_A0, roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0) -> torch.Tensor:
    return torch.tensor([[a0, roll, pitch, yaw]]).expand(n, 4).clone()


def put_at_rest(env: PointToPointEnv, height: float = 1.0, orientation=(1.0, 0.0, 0.0, 0.0),
                linear_velocity=(0.0, 0.0, 0.0)) -> None:
    """Level (or given attitude), at ``height``, zero body rates; goal far enough not to count as reached."""
    n = env.num_envs
    env.set_state(
        position=torch.tensor([0.0, 0.0, height]).expand(n, 3),
        orientation=torch.tensor(orientation).expand(n, 4),
        linear_velocity=torch.tensor(linear_velocity).expand(n, 3),
        angular_velocity=torch.zeros(n, 3),
        goal=torch.tensor([1.0, 1.0, height]).expand(n, 3),
    )


def step(env: PointToPointEnv, act: torch.Tensor):
    """One control step; returns ``(mean linear acceleration [N, 3] world, body rates after [N, 3], output)``."""
    v0 = env.linear_velocity.clone()
    out = env.step(TensorDict({"action": act}, batch_size=[env.num_envs]))
    return (env.linear_velocity - v0) / env.step_dt, env.angular_velocity.clone(), out


def damped_rate(alpha: torch.Tensor, env: PointToPointEnv) -> torch.Tensor:
    """Body rate after one control step from rest under a constant angular acceleration, with the env's
    angular damping ω ← ω / (1 + dt·c) applied after each physics substep (first order in ω: gyroscopic
    terms vanish at these rates to well below the tolerances used)."""
    cfg = env.config
    w = torch.zeros_like(alpha)
    for _ in range(cfg.decimation):
        w = (w + alpha * cfg.physics_dt) / (1.0 + cfg.physics_dt * cfg.angular_damping)
    return w


# ------------------------------------------------------------------------------------ off by default
NEUTRAL = dict(
    thrust_noise_std=0.0, thrust_bias_range=(1.0, 1.0), wind_mean=(0.0, 0.0, 0.0), wind_gust_std=0.0,
    wind_gust_tau=1.0, wind_random_direction=False, drag=(0.0, 0.0, 0.0), motor_time_constant=0.0,
    rotor_failure_prob=0.0, rotor_failure_thrust=0.0, mass_range=(1.0, 1.0), inertia_range=(1.0, 1.0),
    thrust_to_weight_range=(1.0, 1.0), moment_scale_range=(1.0, 1.0),
)


def test_effects_are_off_by_default():
    fx = PointToPointConfig().effects
    assert fx == EffectsConfig(**NEUTRAL)
    assert not fx.wind_enabled and not fx.drag_enabled and not fx.randomizes_body
    assert PointToPointConfig().goal_shift_interval_s == 0 and PointToPointConfig().waypoints is False


def test_default_config_reproduces_clean_dynamics_bit_for_bit():
    n, steps = 16, 40
    default, zeroed = make_env(n, seed=5), make_env(n, seed=5, effects=NEUTRAL)
    g = torch.Generator().manual_seed(0)
    actions = torch.rand(steps, n, 4, generator=g) * 2 - 1
    td_a, td_b = default.reset(), zeroed.reset()
    assert torch.equal(td_a["observation"], td_b["observation"])
    params = dynamics.body_params(AF)
    cfg = default.config
    for t in range(steps):
        state = dynamics.RigidBodyState(default.position, default.orientation, default.linear_velocity,
                                        default.angular_velocity)
        td_a.set("action", actions[t])
        td_b.set("action", actions[t])
        out_a, td_a = default.step_and_maybe_reset(td_a)
        out_b, td_b = zeroed.step_and_maybe_reset(td_b)
        for key in out_a.keys(True, True):
            assert torch.equal(out_a[key], out_b[key]), (t, key)
        # the clean seed physics: wrench of the seed interface, integrated directly
        force, torque = dynamics.seed_wrench(actions[t].clamp(-1, 1), params.mass, AF.thrust_to_weight,
                                             AF.moment_scale, G)
        ref = dynamics.rollout_substeps(state, force, torque, params, cfg.physics_dt, cfg.decimation,
                                        integrator=cfg.integrator, gravity=cfg.gravity,
                                        max_angular_speed=cfg.max_angular_speed,
                                        angular_damping=cfg.angular_damping)
        obs_ref = torch.cat((quat_apply_inverse(ref.orientation, ref.linear_velocity), ref.angular_velocity), -1)
        torch.testing.assert_close(out_a["next", "observation"][:, :6], obs_ref, rtol=1e-6, atol=1e-6)
        torch.testing.assert_close(out_a["next", "info", "position"], ref.position, rtol=1e-6, atol=1e-6)


# ------------------------------------------------------------------------------------ wind and drag
# The exact solution of m v' = -d (v - v_wind) is compared with a first-order integrator: its error is
# O((d/m)·physics_dt), 1.1 % for the largest coefficient used here (0.03 N·s/m on 0.027 kg).
DRAG_RTOL = 1.5e-2
def test_wind_pushes_a_hovering_drone_with_drag_times_wind_over_mass():
    drag = (0.01, 0.02, 0.015)
    wind = (1.5, -0.5, 0.2)
    env = make_env(3, effects=dict(wind_mean=wind, drag=drag))
    env.reset()
    put_at_rest(env)
    accel, rates, _ = step(env, action(3))
    d, w = torch.tensor(drag), torch.tensor(wind)
    # initial acceleration drag·v_wind/m; over the step the air-relative speed shrinks as the drone
    # picks up speed: exact solution of m v' = d (w - v) is v(t) = w (1 - exp(-d t / m))
    expected = w * (1 - torch.exp(-d * env.step_dt / M)) / env.step_dt
    torch.testing.assert_close(accel, expected.expand(3, 3), rtol=DRAG_RTOL, atol=1e-6)
    torch.testing.assert_close(accel, (d * w / M).expand(3, 3), rtol=3 * DRAG_RTOL, atol=1e-6)
    assert torch.equal(rates, torch.zeros_like(rates))  # drag acts at the centre of mass: no torque


def test_drag_acts_in_the_body_frame():
    # yawed +90°: body x points along world +y, body y along world -x. Wind along world +x blows along
    # body -y, so the body-y coefficient applies.
    drag = (0.01, 0.03, 0.02)
    env = make_env(2, effects=dict(wind_mean=(1.0, 0.0, 0.0), drag=drag))
    env.reset()
    c = math.cos(math.pi / 4)
    put_at_rest(env, orientation=(c, 0.0, 0.0, c))
    accel, _, _ = step(env, action(2))
    expected_x = 1.0 * (1 - math.exp(-drag[1] * env.step_dt / M)) / env.step_dt
    torch.testing.assert_close(accel[:, 0], torch.full((2,), expected_x), rtol=DRAG_RTOL, atol=0)
    torch.testing.assert_close(accel[:, 1:], torch.zeros(2, 2), rtol=0, atol=1e-4)


def test_drag_opposes_air_relative_velocity():
    drag = (0.01, 0.02, 0.03)
    v0 = torch.tensor([1.0, -0.5, 0.3])
    env = make_env(2, effects=dict(drag=drag))  # still air
    env.reset()
    put_at_rest(env, linear_velocity=tuple(v0.tolist()))
    accel, _, _ = step(env, action(2))
    assert (accel * v0 < 0).all(), "drag must decelerate along -v"
    d = torch.tensor(drag)
    expected = v0 * (torch.exp(-d * env.step_dt / M) - 1) / env.step_dt
    torch.testing.assert_close(accel, expected.expand(2, 3), rtol=DRAG_RTOL, atol=1e-6)

    # moving with the wind: no air-relative velocity, no drag (hover thrust balances gravity)
    wind = (1.0, 0.5, -0.2)
    env = make_env(2, effects=dict(wind_mean=wind, drag=drag))
    env.reset()
    put_at_rest(env, linear_velocity=wind)
    accel, _, _ = step(env, action(2))
    torch.testing.assert_close(accel, torch.zeros(2, 3), rtol=0, atol=1e-4)

    # with effects off there is no drag at all
    env = make_env(2)
    env.reset()
    put_at_rest(env, linear_velocity=tuple(v0.tolist()))
    accel, _, _ = step(env, action(2))
    torch.testing.assert_close(accel, torch.zeros(2, 3), rtol=0, atol=1e-4)


def test_wind_gusts_have_the_configured_std_and_correlation_time():
    n, std, tau, d = 3000, 0.4, 0.5, 0.02
    env = make_env(n, effects=dict(wind_gust_std=std, wind_gust_tau=tau, drag=(d, d, d)))
    env.reset()
    gusts = []
    for _ in range(2):
        put_at_rest(env)
        accel, _, _ = step(env, action(n))
        gusts.append(accel * M / d)  # air velocity seen by the drone (drone at rest at step start)
    for gust in gusts:
        rel = gust.std(0) / std - 1
        assert (rel.abs() < 5 / math.sqrt(2 * n) + 0.01).all(), gust.std(0)
        assert (gust.mean(0).abs() < 5 * std / math.sqrt(n)).all()
    corr = torch.stack([torch.corrcoef(torch.stack((gusts[0][:, i], gusts[1][:, i])))[0, 1] for i in range(3)])
    expected = math.exp(-env.step_dt / tau)  # Ornstein–Uhlenbeck correlation after one control step
    assert (corr - expected).abs().max() < 0.02, corr


def test_wind_random_direction_keeps_speed():
    n, d = 256, 0.02
    env = make_env(n, effects=dict(wind_mean=(1.0, 0.0, 0.0), wind_random_direction=True, drag=(d, d, d)))
    env.reset()
    put_at_rest(env)
    accel, _, _ = step(env, action(n))
    wind = accel * M / d
    speed = torch.linalg.vector_norm(wind[:, :2], dim=-1)
    torch.testing.assert_close(speed, torch.ones(n), rtol=1e-2, atol=0)
    heading = torch.atan2(wind[:, 1], wind[:, 0])
    for quadrant in range(4):  # the yaw is uniform: every quadrant gets some
        lo = -math.pi + quadrant * math.pi / 2
        assert ((heading >= lo) & (heading < lo + math.pi / 2)).sum() > n / 8


# ------------------------------------------------------------------------------------ actuators
def test_motor_lag_follows_first_order_response():
    """After a step change of the command, thrust and moments approach it as 1 - exp(-t/T)."""
    T = 0.05
    # angular damping off so that the roll rate integrates the applied moment exactly
    env = make_env(2, effects=dict(motor_time_constant=T), angular_damping=0.0)
    env.reset()
    put_at_rest(env)
    accel, rates, _ = step(env, action(2))  # the lag state starts at hover thrust: no transient
    torch.testing.assert_close(accel, torch.zeros(2, 3), rtol=0, atol=1e-4)
    assert rates.abs().max() == 0
    put_at_rest(env)
    # row 0: thrust step hover -> full; row 1: roll-moment step 0 -> 0.5 (at hover thrust)
    cmd = torch.stack((action(1, a0=1.0)[0], action(1, roll=0.5)[0]))
    f_hover, f_max = M * G, AF.thrust_to_weight * M * G
    alpha_cmd = 0.5 * AF.moment_scale / IXX
    dt = env.step_dt
    thrust_frac, moment_frac = [], []
    w_prev = torch.zeros(2)
    for _ in range(6):
        accel, rates, _ = step(env, cmd)
        thrust_frac.append((M * (accel[0, 2] + G) - f_hover) / (f_max - f_hover))  # row 0 stays level
        moment_frac.append((rates[1, 0] - w_prev[1]) / (alpha_cmd * dt))
        w_prev = rates[:, 0].clone()
    for fractions in (torch.stack(thrust_frac), torch.stack(moment_frac)):
        # the mean applied fraction over control step j lies on the curve between t = j·dt and (j+1)·dt
        for j, f in enumerate(fractions.tolist()):
            lo, hi = 1 - math.exp(-j * dt / T), 1 - math.exp(-(j + 1) * dt / T)
            assert lo - 1e-4 <= f <= hi + 1e-4, (j, f, lo, hi)
        # and approaches the command geometrically: (1 - f_{j+1}) / (1 - f_j) = exp(-dt / T)
        ratio = (1 - fractions[1:]) / (1 - fractions[:-1])
        torch.testing.assert_close(ratio, torch.full_like(ratio, math.exp(-dt / T)), rtol=1e-3, atol=0)
    torch.testing.assert_close(torch.stack(moment_frac), torch.stack(thrust_frac), rtol=1e-3, atol=0)


def test_thrust_noise_has_configured_relative_std():
    n, std = 4000, 0.05
    env = make_env(n, effects=dict(thrust_noise_std=std))
    env.reset()
    samples = []
    for _ in range(2):
        put_at_rest(env)
        accel, _, _ = step(env, action(n))
        samples.append(accel[:, 2] / G)  # hover thrust × (1 + std·ε) - weight, per unit weight
        torch.testing.assert_close(accel[:, :2], torch.zeros(n, 2), rtol=0, atol=1e-5)
    for eps in samples:
        assert abs(eps.std().item() / std - 1) < 5 / math.sqrt(2 * n), eps.std()
        assert abs(eps.mean().item()) < 5 * std / math.sqrt(n)
    corr = torch.corrcoef(torch.stack(samples))[0, 1]
    assert abs(corr.item()) < 5 / math.sqrt(n)  # drawn afresh every control step


def test_thrust_bias_stays_in_range_and_is_drawn_per_episode():
    n, lo, hi = 2000, 0.8, 0.95
    env = make_env(n, effects=dict(thrust_bias_range=(lo, hi)))
    env.reset()
    biases = []
    for _ in range(2):
        put_at_rest(env)
        accel, _, _ = step(env, action(n))
        biases.append(1 + accel[:, 2] / G)
    b = biases[0]
    assert b.min() >= lo - 1e-4 and b.max() <= hi + 1e-4
    assert b.min() < lo + 0.05 * (hi - lo) and b.max() > hi - 0.05 * (hi - lo)  # fills the range
    torch.testing.assert_close(biases[1], b, rtol=0, atol=1e-4)  # constant within an episode
    env.reset()
    put_at_rest(env)
    accel, _, _ = step(env, action(n))
    assert (1 + accel[:, 2] / G - b).abs().mean() > 0.01  # re-drawn at reset


@pytest.mark.parametrize("remaining", [0.0, 0.4])
def test_rotor_failure_at_the_fault_step(remaining):
    n = 32
    env = make_env(n, effects=dict(rotor_failure_prob=1.0, rotor_failure_thrust=remaining))
    env.reset()
    fault_step, rotor = env.fault_step.clone(), env.fault_rotor.clone()
    assert ((fault_step >= 0) & (fault_step < env.max_episode_steps)).all()
    assert len(set(rotor.tolist())) == AF.num_rotors
    ok = fault_step >= 1
    env.set_state(step_count=(fault_step - 1).clamp_min(0))
    put_at_rest(env)
    accel, rates, _ = step(env, action(n))  # the step before the fault: nominal
    torch.testing.assert_close(accel[ok], torch.zeros(int(ok.sum()), 3), rtol=0, atol=1e-4)
    assert rates[ok].abs().max() < 1e-5
    put_at_rest(env)
    accel, rates, _ = step(env, action(n))  # the fault step: rotor `rotor` keeps `remaining` of its share
    lost = (1 - remaining) * M * G / AF.num_rotors  # hover: each rotor carries a quarter of the weight
    torch.testing.assert_close(accel[:, 2], torch.full((n,), -lost / M), rtol=1e-2, atol=0)
    pos = torch.tensor(AF.rotor_positions)[rotor]
    spin = torch.tensor(AF.rotor_spin)[rotor]
    # torque change: minus the lever-arm moment r × (0, 0, f) and the drag reaction spin·c_tau·f of the lost thrust
    d_tau = -lost * torch.stack((pos[:, 1], -pos[:, 0], spin * AF.torque_to_thrust), -1)
    alpha = d_tau / torch.tensor([IXX, IYY, IZZ])
    torch.testing.assert_close(rates, damped_rate(alpha, env), rtol=1e-2, atol=1e-4)

    # probability: about that fraction of episodes fails
    env = make_env(2000, effects=dict(rotor_failure_prob=0.3))
    env.reset()
    frac = (env.fault_step >= 0).float().mean().item()
    assert abs(frac - 0.3) < 5 * math.sqrt(0.3 * 0.7 / 2000)


# ------------------------------------------------------------------------------------ domain randomisation
def test_heavier_drone_sinks_at_nominal_hover_action():
    scale = 1.5
    env = make_env(3, effects=dict(mass_range=(scale, scale)))
    env.reset()
    put_at_rest(env)
    accel, _, _ = step(env, action(3))
    torch.testing.assert_close(accel[:, 2], torch.full((3,), -G * (1 - 1 / scale)), rtol=1e-4, atol=0)


def _per_env_scale(env: PointToPointEnv, name: str) -> torch.Tensor:
    """Each env's multiplier of ``name``, inferred from one step from rest."""
    put_at_rest(env)
    if name in ("mass_range", "thrust_to_weight_range"):
        accel, _, _ = step(env, action(env.num_envs))  # nominal hover action
        a_rel = accel[:, 2] / G  # heavier: g (1/s - 1); stronger motors: g (s - 1)
        return 1 / (1 + a_rel) if name == "mass_range" else 1 + a_rel
    _, rates, _ = step(env, action(env.num_envs, roll=0.5))
    ratio = rates[:, 0] / damped_rate(torch.tensor(0.5 * AF.moment_scale / IXX), env)
    return 1 / ratio if name == "inertia_range" else ratio


@pytest.mark.parametrize("name,rng", [("mass_range", (0.8, 1.4)), ("inertia_range", (0.5, 2.0)),
                                      ("thrust_to_weight_range", (0.9, 1.1)), ("moment_scale_range", (0.6, 1.5))])
def test_domain_randomisation_draws_within_range_per_episode(name, rng):
    n, (lo, hi) = 1000, rng
    env = make_env(n, effects={name: rng})
    env.reset()
    s = _per_env_scale(env, name)
    tol = 2e-3 * hi
    assert s.min() >= lo - tol and s.max() <= hi + tol, (s.min(), s.max())
    assert s.min() < lo + 0.05 * (hi - lo) and s.max() > hi - 0.05 * (hi - lo)  # fills the range
    torch.testing.assert_close(_per_env_scale(env, name), s, rtol=2e-3, atol=0)  # constant within the episode
    # partial reset: only the reset rows draw anew
    mask = torch.zeros(n, dtype=torch.bool)
    mask[: n // 2] = True
    env.reset(TensorDict({"_reset": mask.view(-1, 1)}, batch_size=[n]))
    s_new = _per_env_scale(env, name)
    torch.testing.assert_close(s_new[~mask], s[~mask], rtol=2e-3, atol=0)
    assert (s_new[mask] - s[mask]).abs().mean() > 0.1 * (hi - lo)


def test_domain_randomisation_changes_rotational_dynamics_exactly():
    for name, scale, expected in (("inertia_range", 2.0, 0.5), ("moment_scale_range", 1.5, 1.5)):
        env = make_env(2, effects={name: (scale, scale)})
        env.reset()
        put_at_rest(env)
        _, rates, _ = step(env, action(2, roll=0.5, pitch=-0.3))
        alpha = expected * torch.tensor([0.5 * AF.moment_scale / IXX, -0.3 * AF.moment_scale / IYY, 0.0])
        torch.testing.assert_close(rates, damped_rate(alpha, env).expand(2, 3), rtol=1e-3, atol=1e-5)


# ------------------------------------------------------------------------------------ goal shifts, waypoints
def test_goal_shifts_every_interval():
    n, interval = 4, 0.1
    env = make_env(n, goal_shift_interval_s=interval)
    env.reset()
    put_at_rest(env)
    every = round(interval / env.step_dt)  # 5 control steps
    cfg = env.config
    for t in range(1, 3 * every + 1):
        goal = env.goal.clone()
        step(env, action(n))
        moved = (env.goal != goal).any(-1)
        assert moved.tolist() == [t % every == 0] * n, t  # every env at once, only at the interval
        for i, rng in enumerate((cfg.goal_x_range, cfg.goal_y_range, cfg.goal_z_range)):
            assert ((env.goal[:, i] >= rng[0]) & (env.goal[:, i] <= rng[1])).all()


def _observation_is_current(env, out) -> bool:
    return torch.allclose(out["next", "observation"], env.observe(), atol=1e-6)


def test_observation_after_goal_shift_shows_the_new_goal():
    n = 4
    env = make_env(n, goal_shift_interval_s=0.04)  # every 2 steps
    env.reset()
    put_at_rest(env)
    for _ in range(4):
        _, _, out = step(env, action(n))
        assert _observation_is_current(env, out)


def test_waypoints_advance_when_the_goal_condition_holds():
    n = 4
    env = make_env(n, waypoints=True)
    env.reset()
    put_at_rest(env)
    goal = torch.tensor([[0.5, -0.5, 1.0], [-1.0, 1.0, 1.2], [1.5, 1.5, 0.8], [-1.5, -1.5, 1.4]])
    position = goal.clone()
    position[2:, 0] += 1.0  # rows 2 and 3 are 1 m away: not reached
    env.set_state(position=position, goal=goal)
    _, _, out = step(env, action(n))
    reached = out["next", "info", "goal_reached"].view(-1)
    assert reached.tolist() == [True, True, False, False]
    moved = (env.goal != goal).any(-1)
    assert moved.tolist() == [True, True, False, False]
    dist = torch.linalg.vector_norm(env.goal - env.position, dim=-1)
    assert (dist[:2] >= env.config.min_start_goal_distance).all()
    # hovering at the old goal no longer counts as reached: the new goal is elsewhere
    _, _, out = step(env, action(n))
    assert not out["next", "info", "goal_reached"][:2].any()


def test_observation_after_waypoint_advance_shows_the_new_goal():
    n = 2
    env = make_env(n, waypoints=True)
    env.reset()
    put_at_rest(env)
    env.set_state(position=env.goal.clone())
    _, _, out = step(env, action(n))
    assert out["next", "info", "goal_reached"].all()
    assert _observation_is_current(env, out)


# ------------------------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    "kwargs,name",
    [
        (dict(wind_mean=(1.0, 0.0, 0.0)), "drag"),  # wind acts through drag only
        (dict(wind_gust_std=0.5), "drag"),
        (dict(thrust_noise_std=-0.1), "thrust_noise_std"),
        (dict(thrust_noise_std=float("nan")), "thrust_noise_std"),
        (dict(thrust_bias_range=(1.0, 0.9)), "thrust_bias_range"),
        (dict(wind_gust_std=-1.0, drag=(0.01, 0.01, 0.01)), "wind_gust_std"),
        (dict(wind_gust_tau=0.0), "wind_gust_tau"),
        (dict(drag=(-0.01, 0.0, 0.0)), "drag"),
        (dict(drag=(0.01, 0.01)), "drag"),
        (dict(motor_time_constant=-0.01), "motor_time_constant"),
        (dict(rotor_failure_prob=1.5), "rotor_failure_prob"),
        (dict(rotor_failure_thrust=-0.5), "rotor_failure_thrust"),
        (dict(mass_range=(1.2, 0.8)), "mass_range"),
        (dict(inertia_range=(0.0, 1.0)), "inertia_range"),
        (dict(thrust_to_weight_range=(float("nan"), 1.0)), "thrust_to_weight_range"),
        (dict(moment_scale_range=(1.0, 100.0)), "moment_scale_range"),
        (dict(wind_mean=(float("nan"), 0.0, 0.0), drag=(0.01, 0.01, 0.01)), "wind_mean"),
        (dict(wind_mean=(1.0, 0.0), drag=(0.01, 0.01, 0.01)), "wind_mean"),
        (dict(drag=(float("inf"), 0.0, 0.0)), "drag"),
    ],
)
def test_invalid_effects_raise_naming_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=f"effects.{name}"):
        EffectsConfig(**kwargs)
    with pytest.raises(ValueError, match=f"effects.{name}"):
        PointToPointConfig().replace(effects=kwargs)
