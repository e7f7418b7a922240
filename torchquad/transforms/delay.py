"""Actuation and sensing latency as TorchRL transforms.

Both keep a per-env FIFO of the last ``k`` values (``[*batch, k, ...]``), updated out of place with no host
syncs, so they run unchanged on CUDA and under partial resets: rows whose ``"_reset"`` flag is set get their
FIFO refilled (initial action / reset observation), the other rows keep theirs untouched.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from torchrl.data import TensorSpec
from torchrl.envs.transforms import Transform

from ..airframe import crazyflie2
from ._spec import copy_spec_to_out_keys

__all__ = ["ActionDelay", "ObservationDelay", "seed_hover_action"]


def seed_hover_action(thrust_to_weight: float | None = None) -> torch.Tensor:
    """The seed interface's hover action ``(2 / thrust_to_weight - 1, 0, 0, 0)`` (Crazyflie 2.x: TWR 1.9)."""
    airframe = crazyflie2() if thrust_to_weight is None else crazyflie2(thrust_to_weight=float(thrust_to_weight))
    return torch.tensor([airframe.hover_action, 0.0, 0.0, 0.0])


def _check_delay(delay) -> int:
    if isinstance(delay, bool) or not isinstance(delay, int) or delay < 0:
        raise ValueError(f"delay must be an int >= 0 (control steps), got {delay!r}")
    return delay


class _FifoTransform(Transform):
    """Shared reset-mask logic of the delay transforms."""

    def _reset_key(self):
        key = self.__dict__.get("_cached_reset_key")
        if key is None:
            parent = self.parent
            key = parent.reset_keys[0] if parent is not None and len(parent.reset_keys) == 1 else "_reset"
            self.__dict__["_cached_reset_key"] = key
        return key

    def _reset_mask(self, tensordict: TensorDictBase | None, batch_size: torch.Size, device) -> torch.Tensor | None:
        """``[*batch]`` bool mask of the rows to re-initialise, or ``None`` for "all rows"."""
        reset = None if tensordict is None else tensordict.get(self._reset_key(), None)
        if reset is None:
            return None
        reset = reset.to(device)
        if reset.ndim > len(batch_size):
            reset = reset.reshape(*batch_size, -1).any(-1)
        return reset.reshape(batch_size)

    @staticmethod
    def _refill(fifo: torch.Tensor | None, fresh: torch.Tensor, mask: torch.Tensor | None,
                time_dim: int) -> torch.Tensor:
        """``fresh`` ``[*batch, k, ...]`` where ``mask`` is set (or everywhere), ``fifo`` elsewhere."""
        if mask is None or fifo is None or fifo.shape != fresh.shape or fifo.device != fresh.device \
                or fifo.dtype != fresh.dtype:
            return fresh.clone()
        m = mask.reshape(*mask.shape, *([1] * (fresh.ndim - time_dim)))
        return torch.where(m, fresh, fifo)


class ActionDelay(_FifoTransform):
    """The env applies at step ``t`` the action the policy emitted at step ``t − delay``.

    Works on the inverse (action) path: the policy writes ``"action"``; before the base env steps, the
    transform swaps in the action from ``delay`` steps ago (its own copy of the input, so the rollout still
    records the action the policy emitted, as PPO's log-probabilities require). For the first ``delay``
    steps of an episode the env applies ``initial_action``.

    Args:
        delay: latency in control steps (``0`` is the identity; at 50 Hz one step is 20 ms).
        initial_action: ``[A]`` action that fills the FIFO at reset; default the seed interface's
            hover action ``(2/1.9 − 1, 0, 0, 0)`` (:func:`seed_hover_action`).
        action_key: the action entry (default ``"action"``).
    """

    def __init__(self, delay: int, initial_action: Sequence[float] | torch.Tensor | None = None,
                 action_key="action"):
        super().__init__(in_keys=[], out_keys=[], in_keys_inv=[action_key], out_keys_inv=[action_key])
        self.delay = _check_delay(delay)
        init = seed_hover_action() if initial_action is None else torch.as_tensor(initial_action, dtype=torch.float32)
        init = init.detach().flatten().clone()
        if not torch.isfinite(init).all():
            raise ValueError(f"initial_action must be finite, got {initial_action!r}")
        self.register_buffer("initial_action", init, persistent=False)
        self.action_key = action_key
        self._fifo: torch.Tensor | None = None  # [*batch, delay, A], oldest first
        self._action_meta = None  # (dtype, device) of the env's action, read at the first reset

    def _fresh(self, batch_size: torch.Size, device, dtype) -> torch.Tensor:
        if self.initial_action.device != torch.device(device) or self.initial_action.dtype != dtype:
            # move once and keep it there: a host-to-device copy on every reset would synchronise
            self.initial_action = self.initial_action.to(device=device, dtype=dtype)
        init = self.initial_action
        return init.expand(*batch_size, self.delay, init.shape[0])

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        if self.delay == 0:
            return tensordict_reset
        if self._action_meta is None:  # once: validate against the env's action spec
            dtype, spec_device = torch.float32, None
            parent = self.parent
            if parent is not None:
                spec = parent.full_action_spec[self.action_key]
                if spec.shape[-1] != self.initial_action.shape[0]:
                    raise ValueError(f"initial_action has {self.initial_action.shape[0]} values but the env's "
                                     f"{self.action_key!r} has {spec.shape[-1]}")
                dtype, spec_device = spec.dtype, spec.device
            self._action_meta = (dtype, spec_device)
        dtype, spec_device = self._action_meta
        batch_size = tensordict_reset.batch_size
        device = tensordict_reset.device or spec_device or self.initial_action.device
        mask = self._reset_mask(tensordict, batch_size, device)
        self._fifo = self._refill(self._fifo, self._fresh(batch_size, device, dtype), mask, len(batch_size))
        return tensordict_reset

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self.delay == 0:
            return tensordict
        action = tensordict.get(self.action_key)
        fifo = self._fifo
        if fifo is None or fifo.shape[:-2] != action.shape[:-1] or fifo.device != action.device:
            raise RuntimeError("ActionDelay: step called before reset (or the batch/device changed); reset the env")
        t = tensordict.batch_dims  # time axis of the FIFO
        applied = fifo.select(t, 0)
        self._fifo = torch.cat((fifo.narrow(t, 1, self.delay - 1), action.unsqueeze(t).to(fifo.dtype)), dim=t)
        tensordict.set(self.action_key, applied)
        return tensordict

    def extra_repr(self) -> str:
        return f"delay={self.delay}, initial_action={self.initial_action.tolist()}"


class ObservationDelay(_FifoTransform):
    """The policy sees the observation of ``delay`` control steps ago.

    At reset the FIFO is filled with the reset observation, so for the first ``delay`` steps of an episode
    the policy keeps seeing it. The transformed observation replaces ``in_keys`` (or goes to ``out_keys``).

    Args:
        delay: latency in control steps (``0`` is the identity).
        in_keys / out_keys: observation entries (default ``["observation"]``, in place).
    """

    def __init__(self, delay: int, in_keys: Sequence = ("observation",), out_keys: Sequence | None = None):
        in_keys = list(in_keys)
        out_keys = list(in_keys) if out_keys is None else list(out_keys)
        super().__init__(in_keys=in_keys, out_keys=out_keys)
        self.delay = _check_delay(delay)
        self._fifo: dict = {}  # in_key -> [*batch, delay + 1, ...], oldest first

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        batch_size = tensordict_reset.batch_size
        t = len(batch_size)
        mask = None
        for in_key, out_key in zip(self.in_keys, self.out_keys):
            obs = tensordict_reset.get(in_key)
            if mask is None:
                mask = self._reset_mask(tensordict, batch_size, obs.device)
            if self.delay > 0:
                fresh = obs.unsqueeze(t).expand(*batch_size, self.delay + 1, *obs.shape[t:])
                fifo = self._refill(self._fifo.get(in_key), fresh, mask, t)
                self._fifo[in_key] = fifo
                obs = fifo.select(t, 0)
            tensordict_reset.set(out_key, obs)
        return tensordict_reset

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        t = next_tensordict.batch_dims
        for in_key, out_key in zip(self.in_keys, self.out_keys):
            obs = next_tensordict.get(in_key)
            if self.delay > 0:
                fifo = self._fifo.get(in_key)
                if fifo is None or fifo.shape[:t] != obs.shape[:t] or fifo.device != obs.device:
                    raise RuntimeError("ObservationDelay: step called before reset (or the batch/device changed)")
                fifo = torch.cat((fifo.narrow(t, 1, self.delay), obs.unsqueeze(t)), dim=t)
                self._fifo[in_key] = fifo
                obs = fifo.select(t, 0)
            next_tensordict.set(out_key, obs)
        return next_tensordict

    def transform_observation_spec(self, observation_spec: TensorSpec) -> TensorSpec:
        return copy_spec_to_out_keys(self, observation_spec)

    def extra_repr(self) -> str:
        return f"delay={self.delay}, in_keys={self.in_keys}"
