"""Batched rigid-body dynamics of a multirotor, as pure tensor functions.

State (one :class:`RigidBodyState`, ``N`` bodies, any float dtype, any device):

* ``position``         ``[N, 3]`` world frame, m
* ``orientation``      ``[N, 4]`` unit quaternion (w, x, y, z), body → world
* ``linear_velocity``  ``[N, 3]`` world frame, m/s
* ``angular_velocity`` ``[N, 3]`` body frame, rad/s

Equations (Newton–Euler about the centre of mass, world z up, gravity ``-g ẑ``)::

    ṗ = v
    m v̇ = R(q) f_b + f_w - m g ẑ - R(q) D R(q)ᵀ (v - v_wind)      (optional linear drag D = diag(d) body)
    q̇ = ½ q ⊗ (0, ω)
    J ω̇ = τ_b - ω × (J ω)                                       (gyroscopic term included)

``f_b`` and ``τ_b`` are the body-frame force and moment applied at the centre of mass (no lever arm),
``f_w`` an optional extra world-frame force (e.g. wind gusts).

After every step the orientation is renormalised, an optional PhysX-style angular damping
``ω ← ω / (1 + dt·c)`` is applied, and ``|ω|`` is limited to ``max_angular_speed`` (scaling the vector,
so its direction is kept). The limit is what keeps exploring policies finite: the seed's moment scale
gives ~400 rad/s² on a Crazyflie and an unbounded spin overflows float32 within one PPO iteration.

Every function is free of Python-side data-dependent control flow and host syncs, so
``torch.compile`` accepts it and it runs unchanged on CUDA.
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from .airframe import GRAVITY, Airframe

__all__ = [
    "RigidBodyState",
    "BodyParams",
    "body_params",
    "step",
    "rollout_substeps",
    "seed_wrench",
    "rotor_wrench",
    "rotor_thrusts_from_action",
    "kinetic_energy",
    "angular_momentum_world",
    "INTEGRATORS",
]

INTEGRATORS = ("semi_implicit_euler", "rk4")


class RigidBodyState(NamedTuple):
    """Batched rigid-body state; see the module docstring for shapes, frames and units."""

    position: torch.Tensor
    orientation: torch.Tensor
    linear_velocity: torch.Tensor
    angular_velocity: torch.Tensor


class BodyParams(NamedTuple):
    """Mass properties as tensors that broadcast against ``[N, ...]``.

    ``mass`` ``[N, 1]`` or ``[1, 1]`` kg; ``inertia`` and ``inertia_inv`` ``[N, 3, 3]`` or ``[1, 3, 3]``
    kg·m² (body frame); ``drag`` ``[N, 3]`` / ``[1, 3]`` body-frame linear drag coefficients, N·s/m.
    """

    mass: torch.Tensor
    inertia: torch.Tensor
    inertia_inv: torch.Tensor
    drag: torch.Tensor


def body_params(airframe: Airframe, drag=(0.0, 0.0, 0.0), dtype=torch.float32, device=None) -> BodyParams:
    """:class:`BodyParams` with batch dimension 1 from an :class:`~torchquad.airframe.Airframe`."""
    inertia = airframe.inertia_tensor(dtype=torch.float64)
    return BodyParams(
        mass=torch.tensor([[airframe.mass]], dtype=dtype, device=device),
        inertia=inertia.to(dtype=dtype, device=device).unsqueeze(0),
        inertia_inv=torch.linalg.inv(inertia).to(dtype=dtype, device=device).unsqueeze(0),
        drag=torch.tensor([list(drag)], dtype=dtype, device=device),
    )


# ---- small component-wise helpers (fuse well under torch.compile) ------------------------------
def _cross(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    ax, ay, az = a.unbind(-1)
    bx, by, bz = b.unbind(-1)
    return torch.stack((ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx), dim=-1)


def _matvec(m: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    # Broadcast-multiply-sum instead of bmm: a pointwise+reduction pattern that inductor fuses.
    return (m * v.unsqueeze(-2)).sum(-1)


def _rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    xyz = q[..., 1:]
    t = 2.0 * _cross(xyz, v)
    return v + q[..., :1] * t + _cross(xyz, t)


def _rotate_inverse(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    xyz = -q[..., 1:]
    t = 2.0 * _cross(xyz, v)
    return v + q[..., :1] * t + _cross(xyz, t)


def _quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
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


def _normalize(q: torch.Tensor) -> torch.Tensor:
    # A zero-norm quaternion can only come from corrupted input; fall back to identity, never NaN.
    norm = torch.linalg.vector_norm(q, dim=-1, keepdim=True)
    ident = torch.zeros_like(q)
    ident[..., 0] = 1.0
    return torch.where(norm > 1e-12, q / norm.clamp_min(1e-12), ident)


def _derivatives(
    orientation: torch.Tensor,
    linear_velocity: torch.Tensor,
    angular_velocity: torch.Tensor,
    force_body: torch.Tensor,
    torque_body: torch.Tensor,
    params: BodyParams,
    force_world: torch.Tensor | None,
    wind_velocity: torch.Tensor | None,
    gravity: float,
    use_drag: bool,
):
    """Time derivatives ``(ṗ, q̇, v̇, ω̇)`` of the state."""
    body_force = force_body
    if use_drag:
        air_velocity = linear_velocity if wind_velocity is None else linear_velocity - wind_velocity
        body_force = body_force - params.drag * _rotate_inverse(orientation, air_velocity)
    accel = _rotate(orientation, body_force) / params.mass
    if force_world is not None:
        accel = accel + force_world / params.mass
    accel = accel - torch.tensor((0.0, 0.0, gravity), dtype=accel.dtype, device=accel.device)
    omega_quat = torch.cat((torch.zeros_like(angular_velocity[..., :1]), angular_velocity), dim=-1)
    q_dot = 0.5 * _quat_mul(orientation, omega_quat)
    angular_momentum = _matvec(params.inertia, angular_velocity)
    alpha = _matvec(params.inertia_inv, torque_body - _cross(angular_velocity, angular_momentum))
    return linear_velocity, q_dot, accel, alpha


def _limit_angular_velocity(w: torch.Tensor, dt: float, max_angular_speed: float, angular_damping: float):
    if angular_damping > 0.0:
        w = w / (1.0 + dt * angular_damping)
    if max_angular_speed > 0.0:
        speed = torch.linalg.vector_norm(w, dim=-1, keepdim=True)
        w = w * (max_angular_speed / speed.clamp_min(max_angular_speed))
    return w


def step(
    state: RigidBodyState,
    force_body: torch.Tensor,
    torque_body: torch.Tensor,
    params: BodyParams,
    dt: float,
    integrator: str = "semi_implicit_euler",
    force_world: torch.Tensor | None = None,
    wind_velocity: torch.Tensor | None = None,
    gravity: float = GRAVITY,
    max_angular_speed: float = 0.0,
    angular_damping: float = 0.0,
    use_drag: bool = False,
) -> RigidBodyState:
    """Advance the state by ``dt`` seconds under a constant body wrench.

    Args:
        state: current :class:`RigidBodyState` (``N`` bodies).
        force_body: ``[N, 3]`` force at the centre of mass, body frame, N.
        torque_body: ``[N, 3]`` moment about the centre of mass, body frame, N·m.
        params: :class:`BodyParams` (mass, inertia, drag).
        dt: step length, s (> 0).
        integrator: ``"semi_implicit_euler"`` (velocities first, then positions; exponential-map
            rotation update) or ``"rk4"`` (classical 4th order on the full state).
        force_world: optional ``[N, 3]`` extra world-frame force, N (wind gusts, disturbances).
        wind_velocity: optional ``[N, 3]`` world-frame wind (air) velocity, m/s; ``None`` is still air.
        use_drag: apply linear drag ``-D · R(q)ᵀ (v - v_wind)`` in the body frame (``D = params.drag``),
            so drag opposes the air-relative velocity; ``False`` skips it entirely (Isaac Lab has none).
        gravity: m/s², along world -z.
        max_angular_speed: bound on ``|ω|``, rad/s (``0`` disables).
        angular_damping: PhysX-style angular damping coefficient, 1/s (``0`` disables).
    """
    p, q, v, w = state
    args = (force_body, torque_body, params, force_world, wind_velocity, gravity, use_drag)
    if integrator == "semi_implicit_euler":
        _, _, accel, alpha = _derivatives(q, v, w, *args)
        v_new = v + accel * dt
        w_new = w + alpha * dt
        p_new = p + v_new * dt
        # Exact rotation by the new body rate over dt: q ⊗ exp(ω dt / 2); sinc keeps ω → 0 finite.
        half = 0.5 * dt * w_new
        angle = torch.linalg.vector_norm(half, dim=-1, keepdim=True)
        dq = torch.cat((torch.cos(angle), half * torch.sinc(angle / torch.pi)), dim=-1)
        q_new = _quat_mul(q, dq)
    elif integrator == "rk4":
        k1 = _derivatives(q, v, w, *args)
        k2 = _derivatives(q + 0.5 * dt * k1[1], v + 0.5 * dt * k1[2], w + 0.5 * dt * k1[3], *args)
        k3 = _derivatives(q + 0.5 * dt * k2[1], v + 0.5 * dt * k2[2], w + 0.5 * dt * k2[3], *args)
        k4 = _derivatives(q + dt * k3[1], v + dt * k3[2], w + dt * k3[3], *args)
        sixth = dt / 6.0
        p_new = p + sixth * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        q_new = q + sixth * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        v_new = v + sixth * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
        w_new = w + sixth * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
    else:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    w_new = _limit_angular_velocity(w_new, dt, max_angular_speed, angular_damping)
    return RigidBodyState(p_new, _normalize(q_new), v_new, w_new)


def rollout_substeps(
    state: RigidBodyState,
    force_body: torch.Tensor,
    torque_body: torch.Tensor,
    params: BodyParams,
    dt: float,
    substeps: int,
    integrator: str = "semi_implicit_euler",
    force_world: torch.Tensor | None = None,
    wind_velocity: torch.Tensor | None = None,
    gravity: float = GRAVITY,
    max_angular_speed: float = 0.0,
    angular_damping: float = 0.0,
    use_drag: bool = False,
) -> RigidBodyState:
    """``substeps`` consecutive :func:`step` calls under the same wrench (the env's decimation).

    ``substeps`` is a Python int, so under ``torch.compile`` the loop unrolls into one fused kernel.
    """
    for _ in range(substeps):
        state = step(
            state, force_body, torque_body, params, dt, integrator, force_world, wind_velocity,
            gravity, max_angular_speed, angular_damping, use_drag,
        )
    return state


# ---- action interfaces ---------------------------------------------------------------------
def seed_wrench(action: torch.Tensor, mass: torch.Tensor, thrust_to_weight, moment_scale, gravity: float = GRAVITY):
    """The seed task's action interface.

    ``action [N, 4]`` in [-1, 1]: ``F = thrust_to_weight · m · g · (a0 + 1) / 2`` along body +z (N) and
    ``tau = moment_scale · a[1:4]`` (N·m, body roll/pitch/yaw). ``mass`` is ``[N, 1]`` or ``[1, 1]``;
    ``thrust_to_weight`` and ``moment_scale`` are floats or ``[N, 1]`` tensors (domain randomisation).
    Returns ``(force_body [N, 3], torque_body [N, 3])``.
    """
    thrust = thrust_to_weight * mass * gravity * (action[..., :1] + 1.0) * 0.5
    zeros = torch.zeros_like(thrust)
    force = torch.cat((zeros, zeros, thrust), dim=-1)
    torque = moment_scale * action[..., 1:4]
    return force, torque


def rotor_thrusts_from_action(action: torch.Tensor, max_rotor_thrust) -> torch.Tensor:
    """Map per-rotor commands ``[N, R]`` in [-1, 1] to thrusts in ``[0, max_rotor_thrust]`` N."""
    return max_rotor_thrust * (action + 1.0) * 0.5


def rotor_wrench(rotor_thrusts: torch.Tensor, mixer: torch.Tensor):
    """Body wrench from per-rotor thrusts ``[N, R]`` (N) through ``mixer [4, R]``
    (:meth:`~torchquad.airframe.Airframe.mixer_matrix`). Returns ``(force_body, torque_body)``, each ``[N, 3]``."""
    wrench = rotor_thrusts @ mixer.T  # [N, 4] = (F_z, tau_x, tau_y, tau_z)
    zeros = torch.zeros_like(wrench[..., :1])
    return torch.cat((zeros, zeros, wrench[..., :1]), dim=-1), wrench[..., 1:]


# ---- invariants used by tests and diagnostics ----------------------------------------------
def kinetic_energy(state: RigidBodyState, params: BodyParams) -> torch.Tensor:
    """Translational + rotational kinetic energy ``[N]``, J."""
    w = state.angular_velocity
    rot = 0.5 * (w * _matvec(params.inertia, w)).sum(-1)
    trans = 0.5 * params.mass[..., 0] * (state.linear_velocity**2).sum(-1)
    return rot + trans


def angular_momentum_world(state: RigidBodyState, params: BodyParams) -> torch.Tensor:
    """Angular momentum about the centre of mass in the world frame ``[N, 3]``, kg·m²/s."""
    return _rotate(state.orientation, _matvec(params.inertia, state.angular_velocity))
