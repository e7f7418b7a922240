"""Atomic checkpoints of a PPO run, and loading a trained policy back.

A checkpoint is one ``torch.save`` file holding: ``format``/``version`` markers, the run's config as a dict,
actor and critic state (the observation normaliser is inside both), optimiser state, the current learning
rate, frame and iteration counters, training wall-clock so far, and the torch + env RNG states.
Files are written to ``<name>.tmp`` and moved into place with ``os.replace``, so a run killed at any
moment leaves either the previous or the new checkpoint, never a torn one.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

from .models import deterministic_policy_module, make_actor_critic

__all__ = ["CheckpointError", "save_checkpoint", "load_checkpoint", "load_policy", "find_checkpoint",
           "build_actor_critic_from_config"]

FORMAT = "torchquad-ppo"
VERSION = 1


class CheckpointError(RuntimeError):
    """A checkpoint file is missing, corrupt, or incompatible with this version of torchquad."""


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` (plus format markers) to ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"format": FORMAT, "version": VERSION, **payload}, tmp)
    with open(tmp, "rb") as f:  # flush to disk before the rename makes it visible
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load and validate a checkpoint; raise :class:`CheckpointError` with the reason otherwise."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as err:  # truncated or garbage files raise many different errors
        raise CheckpointError(f"checkpoint {path} is corrupt or unreadable: {type(err).__name__}: {err}") from err
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a torchquad PPO checkpoint (format marker missing)")
    if data.get("version") != VERSION:
        raise CheckpointError(f"{path} has checkpoint version {data.get('version')}, this torchquad reads {VERSION}")
    for key in ("config", "actor", "critic"):
        if key not in data:
            raise CheckpointError(f"checkpoint {path} lacks '{key}'")
    return data


def find_checkpoint(path: str | Path) -> Path:
    """Accept a checkpoint file or a run directory (uses ``<run>/checkpoints/last.pt``)."""
    path = Path(path)
    return path / "checkpoints" / "last.pt" if path.is_dir() else path


def build_actor_critic_from_config(config: dict, action_spec=None):
    """``(actor, critic, encoder)`` shaped as the ``model`` section of a saved config dict says."""
    model = config["model"]
    return make_actor_critic(
        actor_hidden=tuple(model["actor_hidden"]),
        critic_hidden=tuple(model["critic_hidden"]),
        activation=model["activation"],
        init_std=model["init_std"],
        normalize_observations=model["normalize_observations"],
        goal_log_scale=model.get("goal_log_scale", 0.0),  # absent from checkpoints written before it existed
        action_spec=action_spec,
    )


def load_policy(path: str | Path) -> tuple[torch.nn.Module, dict]:
    """The deterministic policy ``obs [N, 12] -> action [N, 4]`` of a checkpoint (file or run dir),
    and the run's config dict. Uses the moving-average actor when the run kept one (``model.ema_decay``)."""
    data = load_checkpoint(find_checkpoint(path))
    actor, _, _ = build_actor_critic_from_config(data["config"])
    try:
        # the averaged actor, when the run kept one, is the policy meant for deployment
        actor.load_state_dict(data.get("actor_ema") or data["actor"])
    except RuntimeError as err:
        raise CheckpointError(f"checkpoint {path} does not match its own model config: {err}") from err
    policy = deterministic_policy_module(actor).eval()
    return policy, data["config"]
