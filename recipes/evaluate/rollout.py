"""Deterministic evaluation rollouts: one full episode per env, recorded as :class:`Trajectories`.

The rollout goes through the TorchRL env API (``env.reset()`` then an ``env.step(td)`` / ``step_mdp``
loop, no auto-reset), so TorchRL transforms such as :class:`torchquad.transforms.ActionDelay` can be
stacked on the env. Metrics are always computed from the *true* simulator state (the base env's info and
state), never from a delayed or noisy observation.

Memory: 18 float32 values per env and step plus the reset row (position 3, goal 3, speed 1, body-frame
offset 3, action 4, reward terms 4), i.e. ≈ 150 MB for 4096 episodes × 500 steps.
"""

from __future__ import annotations

from typing import Callable, Sequence

import torch
from torch import nn
from torchrl.envs.utils import step_mdp

from torchquad.envs import PointToPointConfig, PointToPointEnv
from torchquad.frames import quat_apply_inverse

from .metrics import Trajectories

__all__ = ["rollout_episodes", "make_eval_env", "as_obs_policy"]


def base_env(env):
    """The innermost env under any TorchRL ``TransformedEnv`` wrappers."""
    while hasattr(env, "base_env"):
        env = env.base_env
    return env


def as_obs_policy(policy) -> Callable[[torch.Tensor], torch.Tensor]:
    """A ``obs [N, 12] -> action [N, 4]`` callable from a plain module or a TensorDict module
    (reading ``"observation"`` and writing ``"action"``)."""
    try:
        from tensordict import TensorDict
        from tensordict.nn import TensorDictModuleBase
    except ImportError:  # pragma: no cover
        return policy
    if isinstance(policy, TensorDictModuleBase):
        def call(obs: torch.Tensor) -> torch.Tensor:
            td = TensorDict({"observation": obs}, batch_size=obs.shape[:1], device=obs.device)
            return policy(td).get("action")
        return call
    return policy


def make_eval_env(env_config: PointToPointConfig, num_episodes: int, seed: int,
                  transforms: Sequence | None = None):
    """A ``PointToPointEnv`` with ``num_envs=num_episodes``, unstaggered counters and info reporting,
    wrapped in a ``TransformedEnv`` when ``transforms`` are given."""
    cfg = env_config.replace(num_envs=int(num_episodes), stagger_first_episode=False, report_info=True)
    env = PointToPointEnv(cfg, seed=seed)
    if transforms:
        from torchrl.envs import Compose, TransformedEnv
        env = TransformedEnv(env, Compose(*transforms))
    return env


def rollout_episodes(
    env_config: PointToPointConfig,
    policy: nn.Module,
    num_episodes: int,
    seed: int = 0,
    transforms: Sequence | None = None,
    max_steps: int | None = None,
) -> Trajectories:
    """Run ``num_episodes`` envs for one full episode each with a deterministic ``policy``.

    Args:
        env_config: the task; ``num_envs``, ``stagger_first_episode`` and ``report_info`` are overridden.
        policy: ``obs [N, 12] -> action [N, 4]`` (e.g. ``deterministic_policy_module(actor)``), or a
            TensorDict module reading ``"observation"`` and writing ``"action"``.
        num_episodes: episodes (= envs), ``>= 1``.
        seed: env seed (same seed → same starts, goals and noise).
        transforms: optional TorchRL transforms put between the env and the policy (fresh instances).
        max_steps: cap on the grid length (default: the env's time limit, which ends every episode).

    Returns:
        :class:`Trajectories` with ``T = max_steps`` rows; the loop stops early once every env is done.
    """
    if int(num_episodes) < 1:
        raise ValueError(f"num_episodes must be >= 1, got {num_episodes!r}")
    env = make_eval_env(env_config, num_episodes, seed, transforms)
    base = base_env(env)
    horizon = int(max_steps) if max_steps is not None else int(base.max_episode_steps)
    was_training = policy.training if isinstance(policy, nn.Module) else None
    if was_training:
        policy.eval()
    try:
        return _run(env, base, as_obs_policy(policy), horizon)
    finally:
        if was_training:
            policy.train(True)


@torch.no_grad()
def _run(env, base, act, horizon: int) -> Trajectories:
    cfg = base.config
    n = base.num_envs
    dev = base.device
    k_terms = len(base.reward_term_names)

    f32 = dict(dtype=torch.float32, device=dev)
    position = torch.zeros(horizon + 1, n, 3, **f32)
    goal = torch.zeros(horizon + 1, n, 3, **f32)
    speed = torch.zeros(horizon + 1, n, **f32)
    body_offset = torch.zeros(horizon + 1, n, 3, **f32)
    action = torch.zeros(horizon, n, 4, **f32)
    reward_terms = torch.zeros(horizon, n, k_terms, **f32)
    length = torch.full((n,), horizon, dtype=torch.long, device=dev)
    terminated = torch.zeros(n, dtype=torch.bool, device=dev)
    truncated = torch.zeros(n, dtype=torch.bool, device=dev)
    done = torch.zeros(n, dtype=torch.bool, device=dev)

    def record_state(k: int, info) -> None:
        p, g = info.get("position"), info.get("goal")
        position[k], goal[k] = p, g
        speed[k] = torch.linalg.vector_norm(base.linear_velocity, dim=-1)
        body_offset[k] = quat_apply_inverse(base.orientation, p - g)

    td = env.reset()
    record_state(0, td.get("info"))
    steps = 0
    for k in range(horizon):
        a = act(td.get("observation"))
        td.set("action", a)
        td = env.step(td)
        nxt = td.get("next")
        info = nxt.get("info")
        record_state(k + 1, info)
        action[k] = a.clamp(-1.0, 1.0)
        reward_terms[k] = info.get("reward_terms")
        term = nxt.get("terminated").view(n)
        trunc = nxt.get("truncated").view(n)
        now = (term | trunc) & ~done
        length = torch.where(now, torch.full_like(length, k + 1), length)
        terminated |= now & term
        truncated |= now & trunc & ~term
        done |= now
        steps = k + 1
        if (steps % 10 == 0 or dev.type == "cpu") and bool(done.all()):  # fewer host syncs on GPU
            break
        td = step_mdp(td)

    t = steps
    return Trajectories(
        position=position[: t + 1].cpu(), goal=goal[: t + 1].cpu(), speed=speed[: t + 1].cpu(),
        body_offset=body_offset[: t + 1].cpu(), action=action[:t].cpu(), reward_terms=reward_terms[:t].cpu(),
        episode_length=length.clamp_max(t).cpu(), terminated=terminated.cpu(), truncated=truncated.cpu(),
        dt=float(cfg.step_dt), reward_term_names=tuple(base.reward_term_names),
        # Success is judged by the paper's goal condition (0.2 m, 0.1 m/s: Trajectories' defaults), not by
        # the training reward's bonus thresholds, so presets that shape the bonus differently stay comparable.
    )
