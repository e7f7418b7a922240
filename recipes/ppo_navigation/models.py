"""Actor and critic networks for the navigation recipes.

The actor is a Gaussian policy: an MLP gives the action mean ``[N, 4]``; the standard deviation is a
state-independent learned parameter (as rsl_rl does), initialised to ``init_std``. The env clamps
actions to [-1, 1]. Both networks read the 12 observations through the same input encoding: optional
:class:`GoalLogFeatures` (a log-scaled goal vector, for centimetre resolution near the goal), then an
optional :class:`RunningNorm`, so exported policies carry their encoding with them.
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import IndependentNormal, ProbabilisticActor, ValueOperator

__all__ = ["RunningNorm", "GoalLogFeatures", "ObservationEncoder", "GaussianPolicyHead", "make_mlp",
           "make_actor_critic", "ACTIVATIONS"]

GOAL_SLICE = slice(9, 12)  # obs[..., 9:12]: goal position in the body frame, m

ACTIVATIONS = {"relu": nn.ReLU, "elu": nn.ELU, "tanh": nn.Tanh}


class GoalLogFeatures(nn.Module):
    """Replace the body-frame goal vector ``g = obs[..., 9:12]`` (m) by ``sign(g) · ln(1 + |g| / scale)``,
    per component; the other 9 observations pass through. ``scale = 0`` makes it the identity.

    Why: goals are drawn metres away, so after normalisation by the batch's spread a 1 cm error is a
    ~0.005 input change and the learned hover point has centimetres of slack. The log map keeps metres of
    range while giving errors below ``scale`` a slope of ``1 / scale`` (README, Results: with the fast
    preset's other settings, scale 0.02 m halved the median final distance of scale 0.05 m, 0.8 vs 1.7 cm
    over 5 seeds). Monotone and odd, so nothing about the task is hidden; the policy still consumes the
    paper's 12 observations.
    """

    def __init__(self, scale: float = 0.0):
        super().__init__()
        if not (scale >= 0.0 and scale < float("inf")):
            raise ValueError(f"model.goal_log_scale must be >= 0 (m, 0 = off), got {scale!r}")
        self.scale = float(scale)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        if self.scale == 0.0:
            return obs
        g = obs[..., GOAL_SLICE]
        g = torch.sign(g) * torch.log1p(g.abs() * (1.0 / self.scale))
        return torch.cat([obs[..., :GOAL_SLICE.start], g, obs[..., GOAL_SLICE.stop:]], dim=-1)


class RunningNorm(nn.Module):
    """Observation normaliser ``(x - mean) / sqrt(var + eps)``, clipped to ±``clip``.

    Statistics are buffers (saved in checkpoints) updated only by explicit :meth:`update` calls from the
    training loop, never in ``forward``; ``enabled=False`` makes it the identity.
    """

    def __init__(self, size: int, enabled: bool = True, clip: float = 10.0, eps: float = 1e-6):
        super().__init__()
        self.enabled = enabled
        self.clip = clip
        self.eps = eps
        self.register_buffer("mean", torch.zeros(size))
        self.register_buffer("var", torch.ones(size))
        self.register_buffer("count", torch.tensor(0.0))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        if not self.enabled:
            return
        x = x.reshape(-1, x.shape[-1]).to(self.mean.dtype)
        n = x.shape[0]
        batch_mean = x.mean(0)
        batch_var = x.var(0, unbiased=False)
        total = self.count + n
        delta = batch_mean - self.mean
        self.mean += delta * n / total
        self.var.copy_((self.var * self.count + batch_var * n + delta**2 * self.count * n / total) / total)
        self.count.copy_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.enabled:
            return x
        return ((x - self.mean) / torch.sqrt(self.var + self.eps)).clamp(-self.clip, self.clip)


class ObservationEncoder(nn.Module):
    """``features`` then ``norm``: the input encoding shared by actor and critic. :meth:`update` feeds the
    normaliser the *features* of a batch of raw observations (call it from the training loop)."""

    def __init__(self, features: GoalLogFeatures, norm: RunningNorm):
        super().__init__()
        self.features = features
        self.norm = norm

    def update(self, obs: torch.Tensor) -> None:
        self.norm.update(self.features(obs))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.norm(self.features(obs))


def make_mlp(in_features: int, out_features: int, hidden: tuple[int, ...], activation: str) -> nn.Sequential:
    if activation not in ACTIVATIONS:
        raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, got {activation!r}")
    layers: list[nn.Module] = []
    width = in_features
    for h in hidden:
        layers += [nn.Linear(width, h), ACTIVATIONS[activation]()]
        width = h
    layers.append(nn.Linear(width, out_features))
    return nn.Sequential(*layers)


class GaussianPolicyHead(nn.Module):
    """``obs [N, 12] -> (loc [N, 4], scale [N, 4])`` with a state-independent, learned std."""

    def __init__(self, encoder: ObservationEncoder, mlp: nn.Sequential, action_dim: int, init_std: float):
        super().__init__()
        # the encoder's parts are registered directly, so the state-dict keys stay norm.* / mlp.*
        self.features = encoder.features
        self.norm = encoder.norm
        self.mlp = mlp
        self.log_std = nn.Parameter(torch.full((action_dim,), float(init_std)).log())

    def forward(self, obs: torch.Tensor):
        loc = self.mlp(self.norm(self.features(obs)))
        scale = self.log_std.clamp(-7.0, 2.0).exp().expand_as(loc)
        return loc, scale


class ValueHead(nn.Module):
    def __init__(self, encoder: ObservationEncoder, mlp: nn.Sequential):
        super().__init__()
        self.features = encoder.features
        self.norm = encoder.norm
        self.mlp = mlp

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.mlp(self.norm(self.features(obs)))


def make_actor_critic(
    obs_dim: int = 12,
    action_dim: int = 4,
    actor_hidden: tuple[int, ...] = (128, 128),
    critic_hidden: tuple[int, ...] = (128, 128),
    activation: str = "relu",
    init_std: float = 1.0,
    normalize_observations: bool = False,
    goal_log_scale: float = 0.0,
    action_spec=None,
):
    """Build ``(actor, critic, encoder)``: a TorchRL ``ProbabilisticActor`` (keys ``observation`` →
    ``action``, ``action_log_prob``), a ``ValueOperator`` (→ ``state_value``) and their shared
    :class:`ObservationEncoder` (``goal_log_scale`` m for :class:`GoalLogFeatures`, 0 = off; then the
    :class:`RunningNorm` when ``normalize_observations``)."""
    encoder = ObservationEncoder(GoalLogFeatures(goal_log_scale), RunningNorm(obs_dim, enabled=normalize_observations))
    policy_mlp = make_mlp(obs_dim, action_dim, actor_hidden, activation)
    # small last layer: the initial mean action is ~0 and exploration comes from init_std
    with torch.no_grad():
        policy_mlp[-1].weight.mul_(0.01)
        policy_mlp[-1].bias.zero_()
    head = GaussianPolicyHead(encoder, policy_mlp, action_dim, init_std)
    actor = ProbabilisticActor(
        TensorDictModule(head, in_keys=["observation"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"],
        out_keys=["action"],
        spec=action_spec,
        distribution_class=IndependentNormal,
        return_log_prob=True,
        log_prob_key="action_log_prob",
    )
    critic = ValueOperator(ValueHead(encoder, make_mlp(obs_dim, 1, critic_hidden, activation)),
                           in_keys=["observation"])
    return actor, critic, encoder


def deterministic_policy_module(actor: ProbabilisticActor) -> nn.Module:
    """The plain ``obs [N, 12] -> action [N, 4]`` network of an actor (mean action, clamped to [-1, 1]),
    with the input encoding (goal features, normalisation) included; used by evaluation, plots and export."""
    head: GaussianPolicyHead = actor.module[0].module

    class _Deterministic(nn.Module):
        def __init__(self):
            super().__init__()
            self.features = head.features
            self.norm = head.norm
            self.mlp = head.mlp

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            return self.mlp(self.norm(self.features(obs))).clamp(-1.0, 1.0)

    return _Deterministic()
