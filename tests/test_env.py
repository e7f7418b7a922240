"""PointToPointEnv: specs, observations, rewards, dones, resets, determinism, devices and bad input.

Expected values are computed by hand in the tests (quaternions, rotations and rewards written out), never by
calling the env's own kernels. Everything runs the eager kernels (``compile_physics=False``) on small
batches; the compiled path is exercised by ``bench/env_throughput.py``.
"""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from torchquad import dynamics
from torchquad.airframe import crazyflie2
from torchquad.envs import EffectsConfig, PointToPointConfig, PointToPointEnv
from torchquad.envs._step_kernel import hash_uniform

AF = crazyflie2()
HOVER = 2.0 / AF.thrust_to_weight - 1.0
S2 = math.sqrt(0.5)
YAW90 = (S2, 0.0, 0.0, S2)  # (w, x, y, z): +90° about world z


def make_env(n=4, seed=0, **overrides) -> PointToPointEnv:
    overrides.setdefault("stagger_first_episode", False)
    return PointToPointEnv(num_envs=n, seed=seed, **overrides)


def act(n, a0=HOVER, roll=0.0, pitch=0.0, yaw=0.0) -> TensorDict:
    return TensorDict({"action": torch.tensor([[a0, roll, pitch, yaw]]).expand(n, 4).clone()}, batch_size=[n])


def place(env, position=(0.0, 0.0, 1.0), orientation=(1.0, 0.0, 0.0, 0.0), linear_velocity=(0.0, 0.0, 0.0),
          angular_velocity=(0.0, 0.0, 0.0), goal=(1.0, 1.0, 1.0), env_ids=None, **more):
    n = env.num_envs

    def rows(x, k):
        x = torch.as_tensor(x, dtype=torch.float32)
        return x.expand(n, k) if x.ndim == 1 else x

    env.set_state(env_ids=env_ids, position=rows(position, 3), orientation=rows(orientation, 4),
                  linear_velocity=rows(linear_velocity, 3), angular_velocity=rows(angular_velocity, 3),
                  goal=rows(goal, 3), **more)


def leaves(td):
    return [td.get(k) for k in td.keys(True, True)]


# ------------------------------------------------------------------------------------ specs
@pytest.mark.parametrize("report_info", [True, False])
def test_check_env_specs(report_info):
    env = make_env(8, report_info=report_info, stagger_first_episode=True)
    check_env_specs(env)
    assert env.batch_size == torch.Size([8])
    td = env.reset()
    assert td["observation"].shape == (8, 12)
    assert ("info" in td.keys()) == report_info
    td["action"] = env.action_spec.rand()
    out = env.step(td)
    assert out["next", "reward"].shape == (8, 1) and out["next", "done"].dtype == torch.bool
    if report_info:
        assert out["next", "info", "reward_terms"].shape == (8, len(env.reward_term_names))
        assert env.reward_term_names == ("lin_vel", "ang_vel", "distance_to_goal", "goal_reached", "precision")


def test_episode_length_settings():
    assert PointToPointConfig().max_episode_steps == 500
    assert PointToPointConfig(isaac_lab_timeout=True).max_episode_steps == 499
    assert PointToPointConfig.isaac_lab().max_episode_steps == 499
    assert PointToPointConfig().step_dt == pytest.approx(0.02)


# ------------------------------------------------------------------------------------ observation
def test_observation_level_at_rest():
    env = make_env(1)
    env.reset()
    place(env, position=(0.5, -0.5, 1.0), goal=(1.5, 0.5, 0.5))
    obs = env.observe()[0]
    torch.testing.assert_close(obs[0:3], torch.zeros(3))
    torch.testing.assert_close(obs[3:6], torch.zeros(3))
    torch.testing.assert_close(obs[6:9], torch.tensor([0.0, 0.0, -1.0]))  # projected gravity, level
    torch.testing.assert_close(obs[9:12], torch.tensor([1.0, 1.0, -0.5]))  # goal - position, no rotation


def test_observation_yawed_90_degrees():
    env = make_env(1)
    env.reset()
    # yawed +90°: body x = world +y, body y = world -x, body z = world z
    place(env, position=(1.0, 1.0, 1.0), orientation=YAW90, linear_velocity=(1.0, 0.0, 0.0),
          angular_velocity=(0.1, -0.2, 0.3), goal=(1.0, 2.0, 1.5))
    obs = env.observe()[0]
    torch.testing.assert_close(obs[0:3], torch.tensor([0.0, -1.0, 0.0]), atol=1e-6, rtol=0)  # world +x
    torch.testing.assert_close(obs[3:6], torch.tensor([0.1, -0.2, 0.3]))  # body rates pass through
    torch.testing.assert_close(obs[6:9], torch.tensor([0.0, 0.0, -1.0]), atol=1e-6, rtol=0)
    torch.testing.assert_close(obs[9:12], torch.tensor([1.0, 0.0, 0.5]), atol=1e-6, rtol=0)  # goal dead ahead
    place(env, position=(1.0, 1.0, 1.0), orientation=YAW90, goal=(0.0, 1.0, 1.0))  # goal at world -x
    torch.testing.assert_close(env.observe()[0, 9:12], torch.tensor([0.0, 1.0, 0.0]), atol=1e-6, rtol=0)


@pytest.mark.parametrize(
    "quat,gravity_b",
    [
        ((S2, S2, 0.0, 0.0), (0.0, -1.0, 0.0)),  # roll +90°: gravity along body -y
        ((S2, 0.0, S2, 0.0), (1.0, 0.0, 0.0)),  # pitch +90° (nose down): gravity along body +x
        ((math.cos(math.pi / 8), math.sin(math.pi / 8), 0.0, 0.0), (0.0, -S2, -S2)),  # roll 45°
        ((0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),  # upside down
        ((0.0, 0.0, 0.0, 1.0), (0.0, 0.0, -1.0)),  # yaw 180° only: still level
    ],
)
def test_projected_gravity_tilted(quat, gravity_b):
    env = make_env(1)
    env.reset()
    place(env, orientation=quat)
    torch.testing.assert_close(env.observe()[0, 6:9], torch.tensor(gravity_b), atol=1e-6, rtol=0)


def test_tilted_drone_sees_world_velocity_and_goal_in_body_frame():
    env = make_env(1)
    env.reset()
    # pitch +90°: body x = world -z, body z = world +x
    place(env, position=(0.0, 0.0, 1.0), orientation=(S2, 0.0, S2, 0.0), linear_velocity=(0.0, 0.0, 2.0),
          goal=(3.0, 0.0, 1.0))
    obs = env.observe()[0]
    torch.testing.assert_close(obs[0:3], torch.tensor([-2.0, 0.0, 0.0]), atol=1e-6, rtol=0)
    torch.testing.assert_close(obs[9:12], torch.tensor([0.0, 0.0, 3.0]), atol=1e-6, rtol=0)


def test_step_observation_matches_observe():
    env = make_env(16)
    env.reset()
    td = env.reset()
    for _ in range(5):
        td["action"] = torch.rand(16, 4) * 2 - 1
        out = env.step(td)
        torch.testing.assert_close(out["next", "observation"], env.observe())
        td = out["next"]


# ------------------------------------------------------------------------------------ reward
def _reward_env(**overrides):
    # no gravity, no damping and zero thrust: the drone coasts, so the post-step state is known exactly
    env = make_env(3, gravity=0.0, angular_damping=0.0, **overrides)
    env.reset()
    place(env, position=torch.tensor([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]),
          linear_velocity=torch.tensor([[0.3, 0.0, 0.4], [0.05, 0.0, 0.0], [0.0, 0.3, 0.0]]),
          angular_velocity=torch.tensor([[0.0, 0.0, 2.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]),
          goal=torch.tensor([[1.0, 0.0, 1.0], [0.1, 0.0, 1.0], [0.0, 0.1, 1.0]]))
    return env, env.step(act(3, a0=-1.0))["next"]


def _expected_terms(goal_bonus, precision=0.0, precision_scale=0.1):
    dt = 0.02

    def prec(d):
        return dt * precision * (1.0 - math.tanh(d / precision_scale))

    # env 0: moves 0.02 s at (0.3, 0, 0.4) m/s, spins at 2 rad/s about z (a principal axis: no precession)
    d0 = math.hypot(1.0 - 0.3 * dt, 0.4 * dt)
    e0 = [dt * -0.05 * 0.25, dt * -0.01 * 4.0, dt * 15.0 * (1.0 - math.tanh(d0 / 0.8)), 0.0, prec(d0)]
    # env 1: 0.099 m from the goal at 0.05 m/s: inside 0.2 m and below 0.1 m/s, the goal counts as reached
    d1 = 0.1 - 0.05 * dt
    e1 = [dt * -0.05 * 0.05 ** 2, 0.0, dt * 15.0 * (1.0 - math.tanh(d1 / 0.8)), dt * goal_bonus, prec(d1)]
    # env 2: as close, but at 0.3 m/s: too fast to count as reached
    d2 = 0.1 - 0.3 * dt
    e2 = [dt * -0.05 * 0.3 ** 2, 0.0, dt * 15.0 * (1.0 - math.tanh(d2 / 0.8)), 0.0, prec(d2)]
    return torch.tensor([e0, e1, e2]), torch.tensor([d0, d1, d2])


def test_reward_terms_hand_computed():
    env, nxt = _reward_env()
    terms, dist = _expected_terms(goal_bonus=10.0)  # torchquad's documented default w4
    torch.testing.assert_close(nxt["info", "reward_terms"], terms, rtol=1e-5, atol=1e-7)
    torch.testing.assert_close(nxt["reward"][:, 0], terms.sum(-1), rtol=1e-5, atol=1e-7)
    torch.testing.assert_close(nxt["info", "distance"][:, 0], dist, rtol=1e-5, atol=1e-7)
    assert nxt["info", "goal_reached"].view(-1).tolist() == [False, True, False]
    torch.testing.assert_close(nxt["observation"][0, 3:6], torch.tensor([0.0, 0.0, 2.0]))


def test_precision_term_hand_computed_and_off_by_default():
    assert PointToPointConfig().reward.precision == 0.0  # the default reward is the paper's
    _, off = _reward_env()
    assert (off["info", "reward_terms"][:, 4] == 0.0).all()
    env, nxt = _reward_env(reward={"precision": 20.0, "precision_scale": 0.05})
    terms, _ = _expected_terms(goal_bonus=10.0, precision=20.0, precision_scale=0.05)
    torch.testing.assert_close(nxt["info", "reward_terms"], terms, rtol=1e-5, atol=1e-7)
    torch.testing.assert_close(nxt["reward"][:, 0], terms.sum(-1), rtol=1e-5, atol=1e-7)
    # sharper than the paper's term: the env 1 m away gets almost nothing, the one 0.1 m away a lot
    assert terms[0, 4] < 1e-8 and terms[1, 4] > 0.02 * 20.0 * 0.03


def test_reward_without_bonus_is_isaac_labs():
    env, nxt = _reward_env(reward={"goal_bonus": 0.0})
    terms, _ = _expected_terms(goal_bonus=0.0)
    assert terms[1, 3] == 0.0
    torch.testing.assert_close(nxt["reward"][:, 0], terms.sum(-1), rtol=1e-5, atol=1e-7)
    # PointToPointConfig.isaac_lab() has the same reward
    assert PointToPointConfig.isaac_lab().reward.goal_bonus == 0.0


def test_action_mapping_thrust_and_body_moments():
    """``F = 1.9·m·g·(a0+1)/2`` along body z and ``tau = 0.01·a[1:4]`` N·m about body x, y, z."""
    env = make_env(4, angular_damping=0.0)
    env.reset()
    place(env)
    a = torch.tensor([[1.0, 0.0, 0.0, 0.0], [HOVER, 0.5, 0.0, 0.0], [HOVER, 0.0, -0.5, 0.0], [HOVER, 0.0, 0.0, 1.0]])
    env.step(TensorDict({"action": a}, batch_size=[4]))
    dt, (ixx, iyy, izz) = 0.02, (AF.inertia[i][i] for i in range(3))
    # full thrust: 1.9 g up against 1 g down, for 0.02 s
    torch.testing.assert_close(env.linear_velocity[0], torch.tensor([0.0, 0.0, 0.9 * 9.81 * dt]), rtol=1e-5, atol=1e-6)
    assert env.linear_velocity[1:, 2].abs().max() < 1e-4  # hover thrust (the tilt a torque causes is 2nd order)
    # from rest the first-order rate is alpha·t (the gyroscopic term is second order here)
    rates = torch.tensor([[0.0, 0.0, 0.0], [0.005 / ixx * dt, 0, 0], [0, -0.005 / iyy * dt, 0], [0, 0, 0.01 / izz * dt]])
    torch.testing.assert_close(env.angular_velocity, rates, rtol=2e-3, atol=1e-4)


def test_actions_are_clamped():
    a, b = make_env(2), make_env(2)
    a.reset(), b.reset()
    big = TensorDict({"action": torch.tensor([[5.0, -3.0, 2.0, -9.0], [-4.0, 0.0, 1.5, 0.0]])}, batch_size=[2])
    one = TensorDict({"action": torch.tensor([[1.0, -1.0, 1.0, -1.0], [-1.0, 0.0, 1.0, 0.0]])}, batch_size=[2])
    na, nb = a.step(big)["next"], b.step(one)["next"]
    assert torch.equal(na["observation"], nb["observation"]) and torch.equal(na["reward"], nb["reward"])


def test_episode_reward_terms_accumulate():
    env = make_env(4)
    td = env.reset()
    total = torch.zeros(4, len(env.reward_term_names))
    for t in range(1, 6):
        td["action"] = torch.rand(4, 4) * 0.2 - 0.1
        nxt = env.step(td)["next"]
        total += nxt["info", "reward_terms"]
        torch.testing.assert_close(nxt["info", "episode_reward_terms"], total)
        assert (nxt["info", "episode_length"] == t).all()
        td = nxt


# ------------------------------------------------------------------------------------ dones
def test_terminated_outside_the_height_band_truncated_at_the_time_limit():
    env = make_env(5)
    env.reset()
    place(env, position=torch.tensor([[0, 0, 0.05], [0, 0, 2.05], [0, 0, 1.0], [0, 0, 1.0], [0, 0, 0.05]]),
          step_count=torch.tensor([0, 0, 499, 498, 499]))
    nxt = env.step(act(5))["next"]
    assert nxt["terminated"].view(-1).tolist() == [True, True, False, False, True]
    assert nxt["truncated"].view(-1).tolist() == [False, False, True, False, False]  # a crash is not a time-out
    assert nxt["done"].view(-1).tolist() == [True, True, True, False, True]


def test_isaac_lab_timeout_truncates_one_step_earlier():
    env = make_env(2, isaac_lab_timeout=True)
    env.reset()
    place(env, step_count=torch.tensor([498, 497]))
    nxt = env.step(act(2))["next"]
    assert nxt["truncated"].view(-1).tolist() == [True, False]
    assert not nxt["terminated"].any()


@pytest.mark.parametrize("isaac_lab_timeout,steps", [(False, 500), (True, 499)])
def test_a_full_episode_ends_truncated(isaac_lab_timeout, steps):
    env = make_env(2, gravity=0.0, angular_damping=0.0, isaac_lab_timeout=isaac_lab_timeout)
    td = env.reset()
    place(env, goal=(1.0, 1.0, 1.0))
    td["observation"] = env.observe()
    for t in range(1, steps + 1):
        td["action"] = torch.tensor([[-1.0, 0.0, 0.0, 0.0]]).expand(2, 4)
        out, td = env.step_and_maybe_reset(td)
        nxt = out["next"]
        assert bool(nxt["done"].all()) == (t == steps), t
    assert nxt["truncated"].all() and not nxt["terminated"].any()
    assert (nxt["info", "episode_length"] == steps).all()
    assert (td["info", "episode_length"] == 0).all() and not td["done"].any()  # reset for the next episode


@pytest.mark.parametrize("fast_path", [True, False])
def test_terminal_observation_survives_step_and_maybe_reset(fast_path):
    env = make_env(4)
    env._fast_path = fast_path
    td = env.reset()
    place(env, position=torch.tensor([[0, 0, 1.0], [0, 0, 0.05], [0, 0, 1.0], [0, 0, 1.0]]), goal=(0.0, 0.0, 1.0))
    td["observation"] = env.observe()
    td["action"] = act(4)["action"]
    out, root = env.step_and_maybe_reset(td)
    nxt = out["next"]
    assert nxt["done"].view(-1).tolist() == [False, True, False, False]
    # the terminal observation of env 1 is the crashed state: goal 0.95 m straight above, level, at rest
    torch.testing.assert_close(nxt["observation"][1, 9:12], torch.tensor([0.0, 0.0, 0.95]), atol=1e-3, rtol=0)
    assert nxt["info", "position"][1, 2] < 0.1
    # the root is reset: env 1 restarted inside the start box, with fresh counters and no done flag
    torch.testing.assert_close(root["observation"], env.observe())
    assert not root["done"].any() and not root["terminated"].any() and not root["truncated"].any()
    assert 0.5 <= root["info", "position"][1, 2] <= 1.5
    assert root["info", "episode_length"].view(-1).tolist() == [1, 0, 1, 1]
    keep = torch.tensor([True, False, True, True])
    torch.testing.assert_close(root["observation"][keep], nxt["observation"][keep], rtol=0, atol=0)


EFFECTS = EffectsConfig(thrust_noise_std=0.05, thrust_bias_range=(0.9, 1.0), wind_mean=(1.0, 0.5, 0.0),
                        wind_gust_std=0.5, wind_random_direction=True, drag=(0.01, 0.01, 0.02),
                        motor_time_constant=0.03, rotor_failure_prob=0.5, rotor_failure_thrust=0.2,
                        mass_range=(0.8, 1.2), inertia_range=(0.8, 1.2), thrust_to_weight_range=(0.9, 1.1),
                        moment_scale_range=(0.9, 1.1))


def _rollout(env, steps, seed=1, scale=0.5):
    g = torch.Generator().manual_seed(seed)
    td, outs = env.reset(), []
    for _ in range(steps):
        td["action"] = torch.randn(env.num_envs, 4, generator=g) * scale
        out, td = env.step_and_maybe_reset(td)
        outs.append((out["next"].clone(), td.clone()))
    return outs


@pytest.mark.parametrize("hash_rng", [False, True])
@pytest.mark.parametrize("variant", ["default", "effects", "isaac_rk4", "minimal"])
def test_fused_fast_path_returns_what_torchrl_generic_path_returns(variant, hash_rng):
    cfg = {
        "default": PointToPointConfig(num_envs=32),
        "effects": PointToPointConfig(num_envs=32, effects=EFFECTS, start_tilt_max=0.3, start_yaw_range=(-3.0, 3.0),
                                      start_lin_vel_std=0.2, start_ang_vel_std=0.5, goal_mode="relative",
                                      waypoints=True, goal_shift_interval_s=0.5),
        "isaac_rk4": PointToPointConfig.isaac_lab(num_envs=32, episode_length_s=0.5, integrator="rk4"),
        "minimal": PointToPointConfig(num_envs=32, report_info=False, min_start_goal_distance=0.0,
                                      nonfinite_actions="zero", episode_length_s=0.5),
    }[variant]
    runs = []
    for fast in (True, False):
        env = PointToPointEnv(cfg, seed=3)
        env._fast_path, env._hash_rng = fast, hash_rng
        runs.append(_rollout(env, 60))
    dones = 0
    for (n1, r1), (n2, r2) in zip(*runs):
        assert set(n1.keys(True, True)) == set(n2.keys(True, True))
        assert set(r1.keys(True, True)) == set(r2.keys(True, True))
        for key in n1.keys(True, True):
            assert torch.equal(n1[key], n2[key]), key
        for key in r1.keys(True, True):
            assert torch.equal(r1[key], r2[key]), key
        dones += int(n1["done"].sum())
        assert torch.isfinite(n1["observation"]).all()
    assert dones > 0  # resets happened


def test_collector_gets_the_same_data_from_both_paths():
    from tensordict.nn import TensorDictModule
    from torchrl.collectors import Collector

    runs = []
    for fast in (True, False):
        torch.manual_seed(0)
        env = make_env(16, seed=2, stagger_first_episode=True)
        env._fast_path = fast
        policy = TensorDictModule(torch.nn.Sequential(torch.nn.Linear(12, 4), torch.nn.Tanh()),
                                  in_keys=["observation"], out_keys=["action"])
        collector = Collector(env, policy, frames_per_batch=16 * 20, total_frames=16 * 60,
                              auto_register_policy_transforms=False)
        runs.append([batch.clone() for batch in collector])
        collector.shutdown()
    assert sum(int(b["next", "done"].sum()) for b in runs[0]) > 0
    for a, b in zip(*runs):
        assert set(a.keys(True, True)) == set(b.keys(True, True))
        for key in a.keys(True, True):
            assert torch.equal(a[key], b[key]), key


# ------------------------------------------------------------------------------------ resets
def test_partial_reset_touches_only_the_masked_envs():
    env = make_env(8, effects=EffectsConfig(mass_range=(0.5, 1.5), rotor_failure_prob=0.5))
    td = env.reset()
    for _ in range(3):
        td["action"] = torch.rand(8, 4) * 0.4 - 0.2
        td = env.step(td)["next"]
    before = env.get_state()
    mass_before = env.mass_scale.clone()
    faults_before = env.fault_step.clone()
    mask = torch.tensor([True, False, False, True, False, True, False, False])
    out = env.reset(TensorDict({"_reset": mask.view(-1, 1)}, batch_size=[8]))
    after = env.get_state()
    for key in before:
        assert torch.equal(after[key][~mask], before[key][~mask]), key  # bit-identical
    assert torch.equal(env.mass_scale[~mask], mass_before[~mask])
    assert torch.equal(env.fault_step[~mask], faults_before[~mask])
    assert (after["step_count"][mask] == 0).all()
    assert (after["position"][mask] != before["position"][mask]).all()
    assert (env.mass_scale[mask] != mass_before[mask]).all()
    torch.testing.assert_close(out["observation"][mask], env.observe()[mask])


def test_first_episode_counters_are_staggered():
    env = make_env(2000, stagger_first_episode=True)
    env.reset()
    count = env.step_count
    assert ((count >= 0) & (count < 500)).all()
    assert count.min() < 20 and count.max() > 480 and len(count.unique()) > 400
    assert abs(count.float().mean().item() - 249.5) < 15
    env.reset()  # later resets start at zero
    assert (env.step_count == 0).all()
    assert (make_env(16, stagger_first_episode=False).reset()["info", "episode_length"] == 0).all()


def _in(x, rng):
    return bool(((x >= rng[0]) & (x <= rng[1])).all())


@pytest.mark.parametrize("hash_rng", [False, True])
def test_reset_distribution_random_start(hash_rng):
    env = make_env(4096)
    env._hash_rng = hash_rng
    env.reset()
    s = env.get_state()
    p, g = s["position"], s["goal"]
    for i, (sr, gr) in enumerate(zip(((-2, 2), (-2, 2), (0.5, 1.5)), ((-2, 2), (-2, 2), (0.5, 1.5)))):
        assert _in(p[:, i], sr) and _in(g[:, i], gr)
        assert p[:, i].max() - p[:, i].min() > 0.9 * (sr[1] - sr[0])  # spread over the box
        assert g[:, i].max() - g[:, i].min() > 0.9 * (gr[1] - gr[0])
    assert (torch.linalg.vector_norm(g - p, dim=-1) >= 0.5).all()  # min start-goal separation
    torch.testing.assert_close(s["orientation"], torch.tensor([[1.0, 0, 0, 0]]).expand(4096, 4))
    assert (s["linear_velocity"] == 0).all() and (s["angular_velocity"] == 0).all()
    assert abs(p[:, 0].mean().item()) < 0.1 and abs(g[:, 2].mean().item() - 1.0) < 0.05


def test_reset_fixed_start_isaac_lab():
    env = PointToPointEnv(PointToPointConfig.isaac_lab(num_envs=256))
    env.reset()
    s = env.get_state()
    assert (s["position"] == torch.tensor([0.0, 0.0, 0.5])).all()
    g = s["goal"]
    assert _in(g[:, 0], (-2, 2)) and _in(g[:, 1], (-2, 2)) and _in(g[:, 2], (0.5, 1.5))


def test_reset_relative_goals_behind_and_above_with_attitude_and_velocity_noise():
    env = make_env(4096, goal_mode="relative", goal_offset_x_range=(-2.0, -1.0), goal_offset_y_range=(-0.5, 0.5),
                   goal_offset_z_range=(0.2, 0.5), start_z_range=(0.5, 1.2), start_yaw_range=(-math.pi, math.pi),
                   start_tilt_max=0.3, start_lin_vel_std=0.5, start_ang_vel_std=1.0)
    env.reset()
    s = env.get_state()
    w, x, y, z = s["orientation"].unbind(-1)
    yaw = torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    tilt = torch.acos((1 - 2 * (x * x + y * y)).clamp(-1, 1))  # angle between body z and world z
    assert tilt.max() <= 0.3 + 1e-4 and tilt.max() > 0.25
    assert yaw.min() < -3.0 and yaw.max() > 3.0
    off = s["goal"] - s["position"]
    # offset in the start's heading frame (yaw only), as the config defines it
    fwd = off[:, 0] * torch.cos(yaw) + off[:, 1] * torch.sin(yaw)
    left = -off[:, 0] * torch.sin(yaw) + off[:, 1] * torch.cos(yaw)
    assert _in(fwd, (-2.0 - 1e-4, -1.0 + 1e-4))  # behind
    assert _in(left, (-0.5 - 1e-4, 0.5 + 1e-4))
    assert _in(off[:, 2], (0.2 - 1e-5, 0.5 + 1e-5))  # above
    assert abs(s["linear_velocity"].std().item() - 0.5) < 0.03
    assert abs(s["angular_velocity"].std().item() - 1.0) < 0.05


# ------------------------------------------------------------------------------------ determinism
def _flat(outs):
    return [t for n, r in outs for t in leaves(n) + leaves(r)]


def test_same_seed_bit_identical_different_seed_differs():
    cfg = PointToPointConfig(num_envs=16, effects=EffectsConfig(thrust_noise_std=0.05))
    a = _flat(_rollout(PointToPointEnv(cfg, seed=7), 80))
    b = _flat(_rollout(PointToPointEnv(cfg, seed=7), 80))
    c = _flat(_rollout(PointToPointEnv(cfg, seed=8), 80))
    assert all(torch.equal(x, y) for x, y in zip(a, b))
    assert not all(torch.equal(x, y) for x, y in zip(a, c))
    env = PointToPointEnv(cfg, seed=8)
    env.set_seed(7)
    d = _flat(_rollout(env, 80))
    assert all(torch.equal(x, y) for x, y in zip(a, d))


# ------------------------------------------------------------------------------------ devices
def _check_device(env, device):
    td = env.reset()
    assert env.device == torch.device(device)
    td["action"] = env.action_spec.rand()
    out, root = env.step_and_maybe_reset(td)
    out2 = env.step(root.clone())
    for t in leaves(td) + leaves(out) + leaves(root) + leaves(out2):
        assert t.device == torch.device(device) and not t.is_meta
    for t in env.get_state().values():
        assert t.device == torch.device(device)
    assert env.observe().device == torch.device(device)


def test_outputs_on_cpu():
    _check_device(make_env(8, device="cpu"), "cpu")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_outputs_on_cuda():
    _check_device(make_env(8, device="cuda"), "cuda")


# ------------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_nonfinite_action_raises_and_leaves_the_state(bad):
    env = make_env(4)
    env.reset()
    before = env.get_state()
    td = act(4)
    td["action"][2, 1] = bad
    with pytest.raises(RuntimeError, match="NaN or inf"):
        env.step(td)
    with pytest.raises(RuntimeError, match="NaN or inf"):
        env.step_and_maybe_reset(td)
    for key, value in env.get_state().items():
        assert torch.equal(value, before[key]), key


def test_nonfinite_actions_zero_sanitises():
    a, b = make_env(4, nonfinite_actions="zero"), make_env(4, nonfinite_actions="zero")
    a.reset(), b.reset()
    bad, zero = act(4), act(4)
    bad["action"][1] = torch.tensor([float("nan"), float("inf"), -float("inf"), 0.3])
    zero["action"][1] = torch.tensor([0.0, 0.0, 0.0, 0.3])
    na, nb = a.step(bad)["next"], b.step(zero)["next"]
    for key in na.keys(True, True):
        assert torch.equal(na[key], nb[key]), key
    assert torch.isfinite(na["observation"]).all()


@pytest.mark.parametrize("shape", [(4, 3), (5, 4), (4,), (4, 4, 1)])
def test_wrong_action_shape_raises(shape):
    env = make_env(4)
    env.reset()
    with pytest.raises(ValueError, match="action must have shape"):
        env._step(TensorDict({"action": torch.zeros(shape)}, batch_size=[]))


@pytest.mark.parametrize(
    "overrides,name",
    [
        (dict(num_envs=0), "num_envs"),
        (dict(num_envs=-3), "num_envs"),
        (dict(physics_dt=0.0), "physics_dt"),
        (dict(physics_dt=-0.01), "physics_dt"),
        (dict(decimation=0), "decimation"),
        (dict(integrator="euler"), "integrator"),
        (dict(start_x_range=(1.0, -1.0)), "start_x_range"),
        (dict(goal_y_range=(0.0, float("nan"))), "goal_y_range"),
        (dict(goal_z_range=(0.0, 1.0)), "goal_z_range"),  # below min_height: every goal would be a crash site
        (dict(start_z_range=(0.5, 2.5)), "start_z_range"),
        (dict(min_height=2.0, max_height=1.0), "min_height"),
        (dict(start_mode="somewhere"), "start_mode"),
        (dict(nonfinite_actions="ignore"), "nonfinite_actions"),
        (dict(max_angular_speed=-1.0), "max_angular_speed"),
        (dict(reward={"precision_scale": 0.0}), "reward.precision_scale"),
        (dict(reward={"precision": float("inf")}), "reward.precision"),
    ],
)
def test_bad_config_raises_naming_the_parameter(overrides, name):
    with pytest.raises(ValueError, match=name):
        PointToPointEnv(**overrides)


@pytest.mark.parametrize("mass", [0.0, -0.027, float("nan")])
def test_bad_airframe_mass_raises(mass):
    with pytest.raises(ValueError, match="mass"):
        PointToPointEnv(num_envs=2, airframe=crazyflie2(mass=mass))


def test_set_state_rejects_nonfinite_and_zero_quaternions():
    env = make_env(2)
    env.reset()
    before = env.get_state()
    with pytest.raises(ValueError, match="NaN or inf"):
        env.set_state(position=torch.tensor([[0.0, 0.0, float("nan")], [0.0, 0.0, 1.0]]))
    with pytest.raises(ValueError, match="zero-norm"):
        env.set_state(orientation=torch.zeros(2, 4))
    with pytest.raises(ValueError, match="NaN or inf"):
        env.set_state(linear_velocity=torch.tensor([float("inf"), 0.0, 0.0]), goal=torch.zeros(3))
    with pytest.raises(KeyError):
        env.set_state(mass=torch.ones(2))
    for key, value in env.get_state().items():
        assert torch.equal(value, before[key]), key  # a rejected call changes nothing
    env.set_state(orientation=torch.tensor([0.0, 0.0, 0.0, 2.0]), env_ids=torch.tensor([1]))
    torch.testing.assert_close(env.orientation[1], torch.tensor([0.0, 0.0, 0.0, 1.0]))  # normalised
    assert torch.equal(env.orientation[0], before["orientation"][0])


# ------------------------------------------------------------------------------------ robustness
def test_random_actions_for_1000_steps_stay_finite_and_bounded():
    env = make_env(64, stagger_first_episode=True)
    td = env.reset()
    g = torch.Generator().manual_seed(0)
    max_rate = 0.0
    for _ in range(1000):
        td["action"] = torch.randn(64, 4, generator=g)  # std 1: the exploration that spins drones up
        out, td = env.step_and_maybe_reset(td)
        obs = out["next", "observation"]
        assert torch.isfinite(obs).all() and torch.isfinite(out["next", "reward"]).all()
        max_rate = max(max_rate, torch.linalg.vector_norm(obs[:, 3:6], dim=-1).max().item())
    assert max_rate <= env.config.max_angular_speed * (1 + 1e-5)
    norms = torch.linalg.vector_norm(env.orientation, dim=-1)
    torch.testing.assert_close(norms, torch.ones(64), atol=1e-5, rtol=0)


# ------------------------------------------------------------------------------------ building blocks
@pytest.mark.parametrize("integrator", ["semi_implicit_euler", "rk4"])
def test_structure_of_arrays_physics_matches_reference_step(integrator):
    torch.manual_seed(0)
    n = 64
    af = crazyflie2(inertia=((2.4e-5, 1e-6, 0.0), (1e-6, 2.5e-5, 2e-7), (0.0, 2e-7, 3.2e-5)))
    drag = (0.01, 0.02, 0.03)
    state = dynamics.RigidBodyState(torch.randn(n, 3), torch.nn.functional.normalize(torch.randn(n, 4), dim=-1),
                                    torch.randn(n, 3), 20 * torch.randn(n, 3))
    thrust, torque, wind = torch.rand(n, 1) * 0.5, 0.01 * torch.randn(n, 3), torch.randn(n, 3)
    ms, js = torch.rand(n) + 0.5, torch.rand(n) + 0.5
    nominal = dynamics.body_params(af, drag=drag)
    params = dynamics.BodyParams(nominal.mass * ms[:, None], nominal.inertia * js[:, None, None],
                                 nominal.inertia_inv / js[:, None, None], nominal.drag)
    force = torch.cat((torch.zeros(n, 2), thrust), -1)
    ref = dynamics.rollout_substeps(state, force, torque, params, 0.01, 3, integrator, wind_velocity=wind,
                                    max_angular_speed=30.0, angular_damping=0.05, use_drag=True)
    c = dynamics.physics_constants(af, 0.01, integrator, drag=drag, max_angular_speed=30.0, angular_damping=0.05)
    out = dynamics.soa_to_state(dynamics.rollout_soa(dynamics.state_to_soa(state), thrust[:, 0],
                                                     torque.T.contiguous(), c, 3, ms, js, wind.T.contiguous()))
    for a, b in zip(ref, out):
        torch.testing.assert_close(b, a, rtol=1e-5, atol=1e-5)


def test_hash_uniform_stream():
    n = 8192
    iota = torch.arange(n, dtype=torch.int32)
    keys = torch.tensor([12345, -678], dtype=torch.int32)
    rows = torch.stack([hash_uniform(keys, iota, r) for r in range(4)])
    assert ((rows >= 0) & (rows < 1)).all()
    assert abs(rows.mean().item() - 0.5) < 0.01 and abs(rows.var().item() - 1 / 12) < 0.005
    assert abs(torch.corrcoef(rows)[0, 1].item()) < 0.05  # rows independent
    assert abs(torch.corrcoef(torch.stack((rows[0, :-1], rows[0, 1:])))[0, 1].item()) < 0.05  # neighbours too
    assert len(rows.unique()) > 0.99 * rows.numel()
    other = hash_uniform(torch.tensor([12346, -678], dtype=torch.int32), iota, 0)
    assert (other != rows[0]).float().mean() > 0.99


@pytest.mark.slow
def test_compiled_kernels_match_eager_kernels():
    """``compile_physics=True`` runs the same kernels through inductor (same hashed random stream when the
    eager env is switched to it): equal up to float32 rounding, same dones. ~15-30 s: mostly compiling."""
    cfg = PointToPointConfig(num_envs=64, effects=EffectsConfig(thrust_noise_std=0.05, motor_time_constant=0.03),
                             start_tilt_max=0.2)
    runs = []
    for compiled in (False, True):
        env = PointToPointEnv(cfg.replace(compile_physics=compiled), seed=5)
        env._hash_rng = True
        runs.append(_rollout(env, 30, scale=0.3))
    for (n1, r1), (n2, r2) in zip(*runs):
        for key in n1.keys(True, True):
            if n1[key].is_floating_point():
                torch.testing.assert_close(n2[key], n1[key], rtol=1e-4, atol=1e-4)
            else:
                assert torch.equal(n2[key], n1[key]), key
        torch.testing.assert_close(r2["observation"], r1["observation"], rtol=1e-4, atol=1e-4)
