"""Quaternion and rigid-frame math.

Conventions (used everywhere in torchquad):

* Quaternions are stored **scalar first**, ``(w, x, y, z)``, as the last tensor dimension of size 4.
  Isaac Lab 2.x uses the same order; Isaac Lab 3.x, SciPy and ``pytorch3d``-style code may use
  ``(x, y, z, w)`` -- convert with :func:`wxyz_to_xyzw` / :func:`xyzw_to_wxyz`.
* A body orientation ``q`` maps body-frame vectors to the world frame: ``v_world = quat_apply(q, v_body)``.
* Products are Hamilton products: ``quat_mul(a, b)`` applies ``b`` first, then ``a``.
* Euler angles are extrinsic X-Y-Z (roll about world x, then pitch about world y, then yaw about
  world z), i.e. ``q = q_z(yaw) ⊗ q_y(pitch) ⊗ q_x(roll)``, in radians.
* World frame is z-up; gravity points along world ``-z``.

Every function accepts any leading batch shape ``[..., 4]`` / ``[..., 3]``, float32 or float64, and uses
no Python loops, so it can be traced by ``torch.compile`` and runs unchanged on CUDA.

Zero-norm quaternions: :func:`normalize` maps a zero-norm input to the identity rotation
``(1, 0, 0, 0)`` (documented, never NaN); :func:`quat_inv` maps it to the zero quaternion (finite, never
NaN) and is exact for every other norm. Only :func:`check_quat` (a host-syncing validator for user input)
raises ``ValueError``; nothing in the hot path does.
"""

from __future__ import annotations

import math

import torch

__all__ = [
    "quat_mul",
    "quat_conjugate",
    "quat_inv",
    "quat_apply",
    "quat_apply_inverse",
    "quat_from_euler_xyz",
    "euler_xyz_from_quat",
    "quat_from_axis_angle",
    "quat_to_rotation_matrix",
    "yaw_quat",
    "normalize",
    "subtract_frame_transforms",
    "combine_frame_transforms",
    "projected_gravity",
    "identity_quat",
    "check_quat",
    "wxyz_to_xyzw",
    "xyzw_to_wxyz",
]

_EPS = 1e-12


def _check_last_dim(x: torch.Tensor, size: int, name: str) -> None:
    if x.shape[-1] != size:
        raise ValueError(f"{name} must have last dimension {size}, got shape {tuple(x.shape)}")


def identity_quat(*batch_shape: int, dtype=torch.float32, device=None) -> torch.Tensor:
    """Identity rotation ``(1, 0, 0, 0)`` of shape ``[*batch_shape, 4]``."""
    q = torch.zeros(*batch_shape, 4, dtype=dtype, device=device)
    q[..., 0] = 1.0
    return q


def normalize(q: torch.Tensor) -> torch.Tensor:
    """Unit quaternion ``q / |q|`` of shape ``[..., 4]``.

    A zero-norm (or denormal) input is mapped to the identity ``(1, 0, 0, 0)`` instead of NaN; this is the
    documented result the simulator relies on.
    """
    _check_last_dim(q, 4, "q")
    norm = torch.linalg.vector_norm(q, dim=-1, keepdim=True)
    ident = torch.zeros_like(q)
    ident[..., 0] = 1.0
    return torch.where(norm > _EPS, q / norm.clamp_min(_EPS), ident)


def check_quat(q: torch.Tensor, name: str = "quaternion") -> None:
    """Raise ``ValueError`` if ``q`` is not a finite quaternion tensor with non-zero norm.

    This is a validation helper for user input (it syncs with the host); never call it in a step path.
    """
    _check_last_dim(q, 4, name)
    if not torch.isfinite(q).all():
        raise ValueError(f"{name} contains NaN or inf")
    if (torch.linalg.vector_norm(q, dim=-1) < 1e-6).any():
        raise ValueError(f"{name} has a zero-norm entry; a rotation needs |q| > 0")


def quat_conjugate(q: torch.Tensor) -> torch.Tensor:
    """Conjugate ``(w, -x, -y, -z)``; shape ``[..., 4]``."""
    _check_last_dim(q, 4, "q")
    return torch.cat((q[..., :1], -q[..., 1:]), dim=-1)


def quat_inv(q: torch.Tensor) -> torch.Tensor:
    """Inverse ``conjugate(q) / |q|^2``; shape ``[..., 4]``, any norm. Zero-norm input gives a zero
    quaternion (finite, not NaN)."""
    _check_last_dim(q, 4, "q")
    norm_sq = (q * q).sum(dim=-1, keepdim=True)
    # Clamp only at the dtype's smallest normal number: exact for every representable non-zero norm
    # (|q|^2 >= tiny), finite below it (each component is then < sqrt(tiny), so the ratio < 1/sqrt(tiny)).
    return quat_conjugate(q) / norm_sq.clamp_min(torch.finfo(norm_sq.dtype).tiny)


def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product ``a ⊗ b`` (rotation ``b`` first, then ``a``); shapes broadcast, ``[..., 4]``."""
    _check_last_dim(a, 4, "a")
    _check_last_dim(b, 4, "b")
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        dim=-1,
    )


def quat_apply(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate ``v [..., 3]`` by unit quaternion ``q [..., 4]`` (body → world for a body orientation)."""
    _check_last_dim(q, 4, "q")
    _check_last_dim(v, 3, "v")
    xyz, v = torch.broadcast_tensors(q[..., 1:], v)
    t = 2.0 * torch.linalg.cross(xyz, v, dim=-1)
    return v + q[..., :1] * t + torch.linalg.cross(xyz, t, dim=-1)


def quat_apply_inverse(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate ``v [..., 3]`` by ``q⁻¹`` (world → body for a body orientation); ``q`` must be unit norm."""
    _check_last_dim(q, 4, "q")
    return quat_apply(quat_conjugate(q), v)


def quat_to_rotation_matrix(q: torch.Tensor) -> torch.Tensor:
    """Rotation matrix ``[..., 3, 3]`` of a unit quaternion ``[..., 4]`` (columns are body axes in world)."""
    _check_last_dim(q, 4, "q")
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        (
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ),
        dim=-1,
    ).reshape(q.shape[:-1] + (3, 3))


def quat_from_axis_angle(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Quaternion rotating by ``angle [...]`` radians about ``axis [..., 3]`` (normalised here; a zero axis
    gives the identity). ``angle`` may be a float or a tensor broadcastable to ``axis.shape[:-1]``."""
    _check_last_dim(axis, 3, "axis")
    angle = torch.as_tensor(angle, dtype=axis.dtype, device=axis.device)
    batch = torch.broadcast_shapes(axis.shape[:-1], angle.shape)
    axis = axis.expand(batch + (3,))
    angle = angle.expand(batch)
    norm = torch.linalg.vector_norm(axis, dim=-1, keepdim=True)
    unit = torch.where(norm > _EPS, axis / norm.clamp_min(_EPS), torch.zeros_like(axis))
    half = 0.5 * angle.unsqueeze(-1)
    return normalize(torch.cat((torch.cos(half), torch.sin(half) * unit), dim=-1))


def quat_from_euler_xyz(roll: torch.Tensor, pitch: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """Quaternion ``[..., 4]`` from extrinsic X-Y-Z Euler angles (radians), ``q = q_z ⊗ q_y ⊗ q_x``.

    The three angle tensors broadcast against each other (SciPy: ``Rotation.from_euler("xyz", ...)``).
    """
    roll, pitch, yaw = torch.broadcast_tensors(roll, pitch, yaw)
    cr, sr = torch.cos(roll * 0.5), torch.sin(roll * 0.5)
    cp, sp = torch.cos(pitch * 0.5), torch.sin(pitch * 0.5)
    cy, sy = torch.cos(yaw * 0.5), torch.sin(yaw * 0.5)
    return torch.stack(
        (
            cy * cr * cp + sy * sr * sp,
            cy * sr * cp - sy * cr * sp,
            cy * cr * sp + sy * sr * cp,
            sy * cr * cp - cy * sr * sp,
        ),
        dim=-1,
    )


def euler_xyz_from_quat(q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Extrinsic X-Y-Z Euler angles ``(roll, pitch, yaw)``, each ``[...]``, from ``q [..., 4]`` (any norm).

    Roll and yaw lie in ``[-pi, pi)``, pitch in ``[-pi/2, pi/2]``; ``quat_from_euler_xyz`` of the result is
    the same rotation as ``q`` everywhere, gimbal lock included. Computed with the direct quaternion method of
    Bernardes & Viollet (2022, also SciPy's ``as_euler``): every angle comes from an ``atan2``, so pitch stays
    accurate near ``±pi/2`` (an ``asin`` loses half its digits there) and roll/yaw are never NaN. At gimbal
    lock (``|pitch| = pi/2``, where only ``roll ∓ yaw`` is defined) yaw is set to 0 and roll carries the
    rotation. A zero-norm ``q`` reads as the identity (see :func:`normalize`): all three angles 0.
    """
    q = normalize(q)
    w, x, y, z = q.unbind(-1)
    # Permuted components for the Tait-Bryan sequence x-y-z (even permutation, sign +1).
    a, b, c, d = w - y, x + z, y + w, z - x
    n_ab, n_cd = torch.hypot(a, b), torch.hypot(c, d)
    pitch = 2.0 * torch.atan2(n_cd, n_ab) - 0.5 * math.pi
    half_sum, half_diff = torch.atan2(b, a), torch.atan2(d, c)
    eps = 16.0 * torch.finfo(q.dtype).eps  # |(a, b, c, d)| = sqrt(2) for a unit q
    lock_down = n_cd <= eps  # pitch = -pi/2: only roll + yaw = 2 * half_sum is defined
    lock_up = n_ab <= eps  # pitch = +pi/2: only roll - yaw = -2 * half_diff is defined
    roll = torch.where(lock_down, 2.0 * half_sum, torch.where(lock_up, -2.0 * half_diff, half_sum - half_diff))
    yaw = torch.where(lock_down | lock_up, torch.zeros_like(half_sum), half_sum + half_diff)
    two_pi = 2.0 * math.pi
    roll = torch.remainder(roll + math.pi, two_pi) - math.pi
    yaw = torch.remainder(yaw + math.pi, two_pi) - math.pi
    return roll, pitch, yaw


def yaw_quat(q: torch.Tensor) -> torch.Tensor:
    """The heading-only part of ``q``: a rotation about world z by ``q``'s yaw; ``[..., 4]``."""
    q = normalize(q)
    w, x, y, z = q.unbind(-1)
    yaw = torch.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    zero = torch.zeros_like(yaw)
    return torch.stack((torch.cos(yaw * 0.5), zero, zero, torch.sin(yaw * 0.5)), dim=-1)


def subtract_frame_transforms(
    t01: torch.Tensor,
    q01: torch.Tensor,
    t02: torch.Tensor | None = None,
    q02: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Pose of frame 2 expressed in frame 1: ``T12 = T01⁻¹ · T02``.

    Args:
        t01: ``[..., 3]`` position of frame 1 in frame 0 (e.g. the drone in the world, m).
        q01: ``[..., 4]`` orientation of frame 1 in frame 0 (w, x, y, z).
        t02: ``[..., 3]`` position of frame 2 in frame 0 (e.g. the goal); ``None`` means the origin.
        q02: ``[..., 4]`` orientation of frame 2 in frame 0; ``None`` means the identity.

    Returns:
        ``(t12, q12)`` with ``t12 = quat_apply(quat_inv(q01), t02 - t01)`` and
        ``q12 = quat_inv(q01) ⊗ q02`` (``quat_inv(q01)`` when ``q02`` is ``None``).
    """
    q10 = quat_inv(q01)
    q12 = q10 if q02 is None else quat_mul(q10, q02)
    delta = -t01 if t02 is None else t02 - t01
    t12 = quat_apply(q10, delta)
    return t12, q12


def combine_frame_transforms(
    t01: torch.Tensor,
    q01: torch.Tensor,
    t12: torch.Tensor | None = None,
    q12: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Compose ``T02 = T01 · T12``: ``t02 = t01 + quat_apply(q01, t12)``, ``q02 = q01 ⊗ q12``.

    ``t12 = None`` means zero translation and ``q12 = None`` the identity rotation.
    """
    t02 = t01 if t12 is None else t01 + quat_apply(q01, t12)
    q02 = q01 if q12 is None else quat_mul(q01, q12)
    return t02, q02


def projected_gravity(q: torch.Tensor) -> torch.Tensor:
    """Unit gravity direction in the body frame, ``R(q)ᵀ (0, 0, -1)``; ``[..., 3]``. Reads
    ``(0, 0, -1)`` for a level drone; ``q`` must be unit norm."""
    _check_last_dim(q, 4, "q")
    w, x, y, z = q.unbind(-1)
    # Third row of R(q), negated: closed form avoids building a vector and rotating it.
    return torch.stack((-2.0 * (x * z - w * y), -2.0 * (y * z + w * x), -(1.0 - 2.0 * (x * x + y * y))), dim=-1)


def wxyz_to_xyzw(q: torch.Tensor) -> torch.Tensor:
    """Reorder ``(w, x, y, z)`` → ``(x, y, z, w)`` (SciPy, Isaac Lab 3.x)."""
    _check_last_dim(q, 4, "q")
    return torch.cat((q[..., 1:], q[..., :1]), dim=-1)


def xyzw_to_wxyz(q: torch.Tensor) -> torch.Tensor:
    """Reorder ``(x, y, z, w)`` → ``(w, x, y, z)``."""
    _check_last_dim(q, 4, "q")
    return torch.cat((q[..., 3:], q[..., :3]), dim=-1)
