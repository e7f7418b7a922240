"""The recipe's networks: goal features, the shared input encoding, the deterministic policy module."""

from __future__ import annotations

import pytest
import torch

from recipes.ppo_navigation.models import GoalLogFeatures, deterministic_policy_module, make_actor_critic


def test_goal_log_features_map_only_the_goal_and_keep_its_sign_and_order():
    obs = torch.randn(256, 12) * 2.0
    out = GoalLogFeatures(0.05)(obs)
    torch.testing.assert_close(out[:, :9], obs[:, :9])  # velocities and gravity untouched
    g = obs[:, 9:12]
    torch.testing.assert_close(out[:, 9:12], torch.sign(g) * torch.log1p(g.abs() / 0.05))
    assert torch.equal(torch.sign(out[:, 9:12]), torch.sign(g))
    x = torch.linspace(-3.0, 3.0, 601)
    y = GoalLogFeatures(0.05)(torch.cat([torch.zeros(601, 9), x[:, None].expand(601, 3)], -1))[:, 9]
    assert (y.diff() > 0).all()  # strictly monotone: no two goals look alike


def test_goal_log_features_resolve_centimetres():
    # slope 1/scale at the goal: a 1 cm error moves the feature by ~0.2 at scale 0.05 m, against 0.01 raw
    f = GoalLogFeatures(0.05)
    obs = torch.zeros(2, 12)
    obs[1, 9] = 0.01
    assert (f(obs)[1, 9] - f(obs)[0, 9]).item() == pytest.approx(0.182, abs=1e-3)
    # far away the map compresses: 2 m and 4 m differ by far less than 2 m does from 0
    far = torch.zeros(3, 12)
    far[1, 9], far[2, 9] = 2.0, 4.0
    y = f(far)[:, 9]
    assert (y[2] - y[1]) < 0.2 * (y[1] - y[0])


def test_goal_log_features_off_is_identity_and_bad_scale_raises():
    obs = torch.randn(8, 12)
    assert torch.equal(GoalLogFeatures(0.0)(obs), obs)
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="goal_log_scale"):
            GoalLogFeatures(bad)


def test_encoder_normalises_the_features_and_is_shared_by_actor_critic_and_policy():
    actor, critic, encoder = make_actor_critic(actor_hidden=(16,), critic_hidden=(16,),
                                               normalize_observations=True, goal_log_scale=0.05)
    obs = torch.randn(4096, 12) * 3.0
    encoder.update(obs)
    feats = GoalLogFeatures(0.05)(obs)
    torch.testing.assert_close(encoder.norm.mean, feats.mean(0), rtol=1e-4, atol=1e-5)
    z = encoder(obs)
    assert z.mean(0).abs().max() < 1e-3 and (z.std(0) - 1).abs().max() < 1e-2
    head = actor.module[0].module
    assert head.norm is encoder.norm and critic.module.norm is encoder.norm and head.features is encoder.features
    policy = deterministic_policy_module(actor)
    with torch.no_grad():
        loc, _ = head(obs[:8])
        torch.testing.assert_close(policy(obs[:8]), loc.clamp(-1, 1))
    # the features carry no state: checkpoints keep their norm.* / mlp.* keys
    assert not any("features" in k for k in actor.state_dict())
