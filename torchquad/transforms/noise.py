"""Sensor noise on the seed observation, as a TorchRL transform."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import torch
from tensordict import TensorDictBase
from torchrl.data import TensorSpec
from torchrl.envs.transforms import Transform

from ._spec import copy_spec_to_out_keys

__all__ = ["ObservationNoise", "OBSERVATION_GROUPS"]

OBSERVATION_GROUPS: dict[str, slice] = {
    "lin_vel": slice(0, 3),  # body-frame linear velocity, m/s
    "ang_vel": slice(3, 6),  # body-frame angular velocity, rad/s
    "projected_gravity": slice(6, 9),  # gravity direction in the body frame, unitless
    "goal": slice(9, 12),  # goal position in the body frame, m
}
"""The four 3-vectors of the 12-value observation (see :mod:`torchquad.envs.point_to_point`)."""


class ObservationNoise(Transform):
    """Adds zero-mean Gaussian noise to the observation, with one standard deviation per group.

    Each observation group of :data:`OBSERVATION_GROUPS` gets independent noise
    ``N(0, std²)`` per element, per env and per step (also on the reset observation):

    Args:
        lin_vel: std of the body-frame linear velocity noise, m/s.
        ang_vel: std of the body-frame angular velocity (gyro) noise, rad/s.
        projected_gravity: std of the projected-gravity noise (unitless; the noisy vector is not
            renormalised).
        goal: std of the body-frame goal position noise, m.
        std: alternatively, a full per-element std vector (length = observation size); overrides
            the group arguments.
        in_keys / out_keys: observation keys (default ``["observation"]``, written in place).
        generator: a ``torch.Generator`` to draw from (it must live on the observation's device).
        seed: seeds a private generator created lazily on the observation's device; with neither
            ``generator`` nor ``seed`` the global RNG is used. :meth:`manual_seed` reseeds it.

    Zero std everywhere is the identity (the observation is returned untouched). No host syncs.
    The transform is stateless, so partial resets need no special handling: TorchRL keeps the
    non-reset rows of the step's observation.
    """

    def __init__(
        self,
        lin_vel: float = 0.0,
        ang_vel: float = 0.0,
        projected_gravity: float = 0.0,
        goal: float = 0.0,
        *,
        std: Sequence[float] | torch.Tensor | None = None,
        in_keys: Sequence = ("observation",),
        out_keys: Sequence | None = None,
        generator: torch.Generator | None = None,
        seed: int | None = None,
    ):
        in_keys = list(in_keys)
        out_keys = list(in_keys) if out_keys is None else list(out_keys)
        super().__init__(in_keys=in_keys, out_keys=out_keys)
        if std is None:
            groups = {"lin_vel": lin_vel, "ang_vel": ang_vel, "projected_gravity": projected_gravity, "goal": goal}
            std_vec = torch.zeros(12)
            for name, value in groups.items():
                _check_std(name, value)
                std_vec[OBSERVATION_GROUPS[name]] = float(value)
        else:
            std_vec = torch.as_tensor(std, dtype=torch.float32).flatten().clone()
            if std_vec.numel() == 0 or not torch.isfinite(std_vec).all() or (std_vec < 0).any():
                raise ValueError(f"std must be a non-empty vector of finite values >= 0, got {std!r}")
        self.register_buffer("std", std_vec, persistent=False)
        self._enabled = bool((std_vec > 0).any())  # decided once, on the host, at construction
        self._generator = generator
        self._seed = seed

    @classmethod
    def from_groups(cls, stds: Mapping[str, float], **kwargs) -> "ObservationNoise":
        """Build from a ``{group: std}`` mapping, e.g. ``{"ang_vel": 0.05, "goal": 0.01}``."""
        unknown = set(stds) - set(OBSERVATION_GROUPS)
        if unknown:
            raise KeyError(f"unknown observation groups {sorted(unknown)}; known: {list(OBSERVATION_GROUPS)}")
        return cls(**stds, **kwargs)

    def manual_seed(self, seed: int) -> None:
        """Reseed the private generator (created on the next call, on the observation's device)."""
        self._seed = int(seed)
        self._generator = None

    def _get_generator(self, device: torch.device) -> torch.Generator | None:
        if self._generator is None and self._seed is not None:
            self._generator = torch.Generator(device=device)
            self._generator.manual_seed(self._seed)
        return self._generator

    def _apply_transform(self, obs: torch.Tensor) -> torch.Tensor:
        if not self._enabled:
            return obs
        if self.std.device != obs.device or self.std.dtype != obs.dtype:
            self.std = self.std.to(device=obs.device, dtype=obs.dtype)  # follow the data's device, once
        std = self.std
        if obs.shape[-1] != std.shape[-1]:
            raise ValueError(f"ObservationNoise has {std.shape[-1]} stds but the observation has "
                             f"{obs.shape[-1]} values")
        noise = torch.randn(obs.shape, generator=self._get_generator(obs.device), device=obs.device, dtype=obs.dtype)
        return obs + noise * std

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: TensorSpec) -> TensorSpec:
        return copy_spec_to_out_keys(self, observation_spec)

    def extra_repr(self) -> str:
        parts = [f"{k}={self.std[s].tolist()}" for k, s in OBSERVATION_GROUPS.items() if self.std.numel() >= s.stop]
        return ", ".join(parts) if parts else f"std={self.std.tolist()}"


def _check_std(name: str, value) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ValueError(f"ObservationNoise {name} std must be a finite number >= 0, got {value!r}")
