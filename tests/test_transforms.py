"""Robustness transforms: action / observation latency and observation noise (torchquad.transforms)."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.utils import check_env_specs

from torchquad.envs import PointToPointEnv
from torchquad.transforms import OBSERVATION_GROUPS, ActionDelay, ObservationDelay, ObservationNoise, seed_hover_action

HOVER = torch.tensor([2.0 / 1.9 - 1.0, 0.0, 0.0, 0.0])


def make_env(n: int = 4, seed: int = 0, **overrides) -> PointToPointEnv:
    return PointToPointEnv(num_envs=n, seed=seed, stagger_first_episode=False, **overrides)


def spy_on_applied_actions(base: PointToPointEnv) -> list[torch.Tensor]:
    """Record the action the base env actually receives in every ``_step``."""
    applied: list[torch.Tensor] = []
    original = base._step

    def _step(tensordict):
        applied.append(tensordict.get("action").clone())
        return original(tensordict)

    base._step = _step
    return applied


def small_random_actions(steps: int, n: int, seed: int = 1) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(steps, n, 4, generator=g) * 2 - 1) * 0.5  # stays airborne for the steps used here


def reset_mask_td(mask: torch.Tensor) -> TensorDict:
    return TensorDict({"_reset": mask.view(-1, 1)}, batch_size=[mask.numel()])


# --------------------------------------------------------------------------------------------- ActionDelay
def test_seed_hover_action():
    assert torch.allclose(seed_hover_action(), HOVER)
    assert seed_hover_action(2.0)[0] == 0.0


@pytest.mark.parametrize("k", [0, 1, 3])
def test_action_delay_applies_action_from_k_steps_ago(k):
    n, steps = 4, 8
    env = TransformedEnv(make_env(n), ActionDelay(k))
    applied = spy_on_applied_actions(env.base_env)
    actions = small_random_actions(steps, n)
    td = env.reset()
    for t in range(steps):
        td.set("action", actions[t].clone())
        td, td_root = env.step_and_maybe_reset(td)
        assert torch.equal(td["action"], actions[t]), "the rollout must keep the action the policy emitted"
        td = td_root
    assert len(applied) == steps
    for t in range(steps):
        expected = actions[t - k] if t >= k else HOVER.expand(n, 4)
        assert torch.equal(applied[t], expected), f"step {t}: applied action is not the one from step {t - k}"

    # the physics follows the delayed sequence: a plain env driven by it ends in the same state bit for bit
    reference = make_env(n)
    td_ref = reference.reset()
    for t in range(steps):
        td_ref.set("action", applied[t])
        _, td_ref = reference.step_and_maybe_reset(td_ref)
    for key, value in reference.get_state().items():
        assert torch.equal(value, env.base_env.get_state()[key]), key


def test_action_delay_custom_initial_action_and_physics():
    n = 3
    init = torch.tensor([1.0, 0.0, 0.0, 0.0])  # full thrust: 0.9 g up while the delay lasts
    env = TransformedEnv(make_env(n), ActionDelay(2, initial_action=init))
    base = env.base_env
    td = env.reset()
    dt = base.step_dt
    for t in range(3):
        v0 = base.linear_velocity[:, 2].clone()
        td.set("action", torch.full((n, 4), -1.0) * torch.tensor([1.0, 0, 0, 0]))  # zero thrust commanded
        _, td = env.step_and_maybe_reset(td)
        accel = (base.linear_velocity[:, 2] - v0) / dt
        expected = 0.9 * 9.81 if t < 2 else -9.81  # the commanded free fall only arrives after 2 steps
        assert torch.allclose(accel, torch.full_like(accel, expected), rtol=1e-4), (t, accel)


def test_action_delay_partial_reset_reinitialises_only_reset_rows():
    n, k = 6, 2
    env = TransformedEnv(make_env(n), ActionDelay(k))
    applied = spy_on_applied_actions(env.base_env)
    a = small_random_actions(6, n, seed=2)
    td = env.reset()
    for t in range(2):
        td.set("action", a[t].clone())
        _, td = env.step_and_maybe_reset(td)
    mask = torch.tensor([True, False, True, False, False, True])
    td = env.reset(reset_mask_td(mask))
    for t in range(2, 6):
        td.set("action", a[t].clone())
        _, td = env.step_and_maybe_reset(td)
    hover = HOVER.expand(n, 4)
    m = mask.view(n, 1)
    # reset rows restart with the hover action; the others continue their own history untouched
    assert torch.equal(applied[2], torch.where(m, hover, a[0]))
    assert torch.equal(applied[3], torch.where(m, hover, a[1]))
    assert torch.equal(applied[4], a[2])
    assert torch.equal(applied[5], a[3])


def test_action_delay_validation():
    with pytest.raises(ValueError, match="delay"):
        ActionDelay(-1)
    with pytest.raises(ValueError, match="delay"):
        ActionDelay(1.5)
    env = TransformedEnv(make_env(2), ActionDelay(1, initial_action=[0.0, 0.0]))
    with pytest.raises(ValueError, match="initial_action"):
        env.reset()


# ---------------------------------------------------------------------------------------- ObservationDelay
@pytest.mark.parametrize("k", [0, 1, 3])
def test_observation_delay_shows_observation_of_k_steps_ago(k):
    n, steps = 4, 8
    env = TransformedEnv(make_env(n), ObservationDelay(k))
    base = env.base_env
    actions = small_random_actions(steps, n, seed=3)
    td = env.reset()
    raw = [base.observe().clone()]
    seen = [td["observation"].clone()]
    for t in range(steps):
        td.set("action", actions[t])
        td, td_root = env.step_and_maybe_reset(td)
        raw.append(base.observe().clone())
        seen.append(td["next", "observation"].clone())
        td = td_root
    for t in range(steps + 1):
        assert torch.equal(seen[t], raw[max(t - k, 0)]), f"step {t}"
    if k > 0:
        assert not torch.equal(raw[1], raw[0])  # the test would be vacuous otherwise


def test_observation_delay_partial_reset_explicit():
    n, k = 5, 2
    env = TransformedEnv(make_env(n), ObservationDelay(k))
    base = env.base_env
    a = small_random_actions(6, n, seed=4)
    td = env.reset()
    raw = [base.observe().clone()]
    for t in range(3):
        td.set("action", a[t])
        _, td = env.step_and_maybe_reset(td)
        raw.append(base.observe().clone())
    seen_before = td["observation"].clone()
    assert torch.equal(seen_before, raw[1])
    mask = torch.tensor([False, True, False, False, True])
    m = mask.view(n, 1)
    td = env.reset(td.set("_reset", m.clone()))
    reset_obs = base.observe().clone()
    assert torch.equal(td["observation"], torch.where(m, reset_obs, seen_before))
    seen = []
    for t in range(3, 6):
        td.set("action", a[t])
        td, td_root = env.step_and_maybe_reset(td)
        raw.append(base.observe().clone())
        seen.append(td["next", "observation"].clone())
        td = td_root
    # non-reset rows continue their chain o_{t-k}; reset rows show the reset observation for k steps
    assert torch.equal(seen[0], torch.where(m, reset_obs, raw[2]))
    assert torch.equal(seen[1], torch.where(m, reset_obs, raw[3]))
    assert torch.equal(seen[2], raw[4])  # = the first post-reset observation for the reset rows


def test_observation_delay_partial_reset_after_crash():
    """A real episode end (crash) through ``step_and_maybe_reset`` re-initialises only that row."""
    n, k = 4, 1
    env = TransformedEnv(make_env(n), ObservationDelay(k))
    base = env.base_env
    td = env.reset()
    hover = HOVER.expand(n, 4).clone()
    td.set("action", hover)
    _, td = env.step_and_maybe_reset(td)
    prev_raw = base.observe().clone()
    z = base.position[:, 2].clone()
    z[2] = 0.105
    base.set_state(position=torch.cat((base.position[:, :2], z.unsqueeze(-1)), -1))
    base.set_state(env_ids=torch.tensor([2]), linear_velocity=torch.tensor([0.0, 0.0, -2.0]))
    td.set("action", hover)
    td, td_root = env.step_and_maybe_reset(td)
    assert td["next", "terminated"].view(-1).tolist() == [False, False, True, False]
    # the terminal step still shows the delayed observation for every row
    assert torch.equal(td["next", "observation"], prev_raw)
    after_reset = base.observe().clone()
    assert torch.equal(td_root["observation"][2], after_reset[2])  # reset row: the reset observation
    assert torch.equal(td_root["observation"][[0, 1, 3]], prev_raw[[0, 1, 3]])  # others untouched
    td_root.set("action", hover)
    td, _ = env.step_and_maybe_reset(td_root)
    obs = td["next", "observation"]
    assert torch.equal(obs[2], after_reset[2])
    assert torch.equal(obs[[0, 1, 3]], after_reset[[0, 1, 3]])  # their o_{t-1}


def test_observation_delay_out_key_and_validation():
    env = TransformedEnv(make_env(3), ObservationDelay(2, out_keys=["delayed_observation"]))
    assert "delayed_observation" in env.observation_spec.keys()
    td = env.reset()
    assert torch.equal(td["delayed_observation"], td["observation"])
    check_env_specs(env)
    with pytest.raises(ValueError, match="delay"):
        ObservationDelay(-2)


# ---------------------------------------------------------------------------------------- ObservationNoise
def test_noise_has_requested_std_per_group():
    n = 2048
    stds = {"lin_vel": 0.1, "ang_vel": 0.2, "projected_gravity": 0.03, "goal": 0.5}
    env = TransformedEnv(make_env(n), ObservationNoise(**stds, seed=0))
    base = env.base_env
    td = env.reset()
    samples = [td["observation"] - base.observe()]
    td.set("action", HOVER.expand(n, 4).clone())
    td, _ = env.step_and_maybe_reset(td)
    samples.append(td["next", "observation"] - base.observe())
    for noise in samples:
        for name, sl in OBSERVATION_GROUPS.items():
            x = noise[:, sl].reshape(-1).double()
            m = x.numel()
            # std of the sample std is ~ std / sqrt(2 m) (~0.9 % here); allow 5 sigma
            assert abs(x.std().item() / stds[name] - 1) < 5 / math.sqrt(2 * m), (name, x.std().item())
            assert abs(x.mean().item()) < 5 * stds[name] / math.sqrt(m), (name, x.mean().item())
    # fresh noise every step, independent of the previous one
    corr = torch.corrcoef(torch.stack((samples[0].reshape(-1), samples[1].reshape(-1))))[0, 1]
    assert abs(corr.item()) < 5 / math.sqrt(samples[0].numel())


def test_noise_zero_std_is_identity():
    env = TransformedEnv(make_env(16), ObservationNoise())
    td = env.reset()
    assert torch.equal(td["observation"], env.base_env.observe())
    td.set("action", HOVER.expand(16, 4).clone())
    td, _ = env.step_and_maybe_reset(td)
    assert torch.equal(td["next", "observation"], env.base_env.observe())
    # a zero-std group is left exactly as it is while the others are noisy
    env = TransformedEnv(make_env(16), ObservationNoise(ang_vel=0.1, seed=1))
    td = env.reset()
    clean = env.base_env.observe()
    for name, sl in OBSERVATION_GROUPS.items():
        same = torch.equal(td["observation"][:, sl], clean[:, sl])
        assert same == (name != "ang_vel"), name


def test_noise_seeding_and_generator():
    def first_obs(transform):
        return TransformedEnv(make_env(8), transform).reset()["observation"]

    a = first_obs(ObservationNoise(goal=0.1, seed=7))
    b = first_obs(ObservationNoise(goal=0.1, seed=7))
    c = first_obs(ObservationNoise(goal=0.1, seed=8))
    d = first_obs(ObservationNoise(goal=0.1, generator=torch.Generator().manual_seed(7)))
    assert torch.equal(a, b) and torch.equal(a, d) and not torch.equal(a, c)
    t = ObservationNoise(goal=0.1, seed=8)
    t.manual_seed(7)
    assert torch.equal(first_obs(t), a)


def test_noise_validation_and_full_std_vector():
    with pytest.raises(ValueError, match="lin_vel"):
        ObservationNoise(lin_vel=-0.1)
    with pytest.raises(ValueError, match="goal"):
        ObservationNoise(goal=float("nan"))
    with pytest.raises(KeyError, match="wind"):
        ObservationNoise.from_groups({"wind": 1.0})
    std = torch.zeros(12)
    std[4] = 0.3
    t = ObservationNoise(std=std, seed=0)
    td = TensorDict({"observation": torch.zeros(4000, 12)}, batch_size=[4000])
    out = t(td)["observation"]
    assert (out[:, torch.arange(12) != 4] == 0).all()
    assert abs(out[:, 4].std().item() - 0.3) < 0.3 * 0.06


# ---------------------------------------------------------------------------------------- specs / compose
@pytest.mark.parametrize(
    "transform",
    [
        lambda: ActionDelay(2),
        lambda: ObservationDelay(2),
        lambda: ObservationNoise(lin_vel=0.05, ang_vel=0.1, projected_gravity=0.01, goal=0.02, seed=0),
        lambda: Compose(ActionDelay(1), ObservationDelay(1), ObservationNoise(ang_vel=0.1, seed=0)),
    ],
    ids=["action_delay", "observation_delay", "noise", "composed"],
)
def test_check_env_specs(transform):
    env = TransformedEnv(make_env(4), transform())
    check_env_specs(env)
    rollout = env.rollout(5, break_when_any_done=False)
    assert rollout.batch_size == (4, 5)
    assert torch.isfinite(rollout["next", "observation"]).all()


def test_composed_delays_add_up():
    """Action delay k_a and observation delay k_o: the policy's reaction to a state shows in the sensed
    state only k_a + k_o steps later, and the observation noise sits on top."""
    n = 2
    env = TransformedEnv(make_env(n), Compose(ActionDelay(1), ObservationDelay(2)))
    base = env.base_env
    td = env.reset()
    raw, seen, applied = [base.observe().clone()], [td["observation"].clone()], spy_on_applied_actions(base)
    actions = small_random_actions(5, n, seed=9)
    for t in range(5):
        td.set("action", actions[t])
        td, td_root = env.step_and_maybe_reset(td)
        raw.append(base.observe().clone())
        seen.append(td["next", "observation"].clone())
        td = td_root
    for t in range(6):
        assert torch.equal(seen[t], raw[max(t - 2, 0)])
    assert torch.equal(applied[0], HOVER.expand(n, 4))
    for t in range(1, 5):
        assert torch.equal(applied[t], actions[t - 1])


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_transforms_follow_cuda_device_without_host_sync():
    n = 64
    dev = torch.device("cuda")
    env = TransformedEnv(make_env(n, device="cuda"), Compose(
        ActionDelay(2), ObservationDelay(1), ObservationNoise(ang_vel=0.1, seed=0)))
    td = env.reset()
    assert td["observation"].device.type == "cuda"
    action = HOVER.to(dev).expand(n, 4).clone()
    td.set("action", action)
    td, td_root = env.step_and_maybe_reset(td)
    # the transforms' own work, called directly, must not synchronise with the host
    delay, obs_delay, noise = env.transform[0], env.transform[1], env.transform[2]
    step_in = TensorDict({"action": action}, batch_size=[n], device=dev)
    next_td = TensorDict({"observation": torch.zeros(n, 12, device=dev)}, batch_size=[n], device=dev)
    reset_td = TensorDict({"_reset": torch.zeros(n, 1, dtype=torch.bool, device=dev)}, batch_size=[n], device=dev)
    torch.cuda.synchronize()
    torch.cuda.set_sync_debug_mode("error")
    try:
        delay._inv_call(step_in.clone(False))
        obs_delay._step(step_in, next_td.clone(False))
        noise._call(next_td.clone(False))
        delay._reset(reset_td, next_td.clone(False))
        obs_delay._reset(reset_td, next_td.clone(False))
    finally:
        torch.cuda.set_sync_debug_mode("default")
