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

Two implementations of the same equations:

* :func:`step` / :func:`rollout_substeps` take a :class:`RigidBodyState` of ``[N, k]`` tensors and a
  :class:`BodyParams` of tensors: the reference, general and easy to read.
* :func:`step_components` / :func:`rollout_soa` are the *structure-of-arrays* fast path used by the
  environments: every vector is a tuple of ``[N]`` component tensors (the state packed as one ``[13, N]``
  tensor, rows ``p(3) q(4) v(3) ω(3)``, see :func:`state_to_soa`) and the mass properties and options
  are plain Python numbers (:class:`PhysicsConstants`), so zero entries of the inertia tensor cost
  nothing and ``torch.compile`` fuses a whole multi-substep call into one vectorised loop (≈4× faster than
  compiling the ``[N, 3]`` version on CPU). Per-env domain randomisation enters as optional ``[N]``
  ``mass_scale`` / ``inertia_scale`` tensors. Both paths agree to float32 rounding (tested).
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
    "PhysicsConstants",
    "physics_constants",
    "step_components",
    "rollout_soa",
    "state_to_soa",
    "soa_to_state",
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
        # bound the rate before it turns the body (as PhysX does), so the pose moves at the reported rate
        w_new = _limit_angular_velocity(w + alpha * dt, dt, max_angular_speed, angular_damping)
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
        w_new = _limit_angular_velocity(w_new, dt, max_angular_speed, angular_damping)
    else:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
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


# ---- structure-of-arrays fast path ---------------------------------------------------------
class PhysicsConstants(NamedTuple):
    """Static (Python-number) physics options for :func:`step_components` / :func:`rollout_soa`.

    ``inertia`` and ``inertia_inv`` are the body-frame 3×3 tensors flattened row-major (9 floats, kg·m²
    and 1/(kg·m²)); ``drag`` the three body-frame linear drag coefficients, N·s/m (all zero: no drag);
    the rest as in :func:`step`. Build one with :func:`physics_constants`.
    """

    mass: float
    inertia: tuple
    inertia_inv: tuple
    drag: tuple = (0.0, 0.0, 0.0)
    dt: float = 0.01
    integrator: str = "semi_implicit_euler"
    gravity: float = GRAVITY
    max_angular_speed: float = 0.0
    angular_damping: float = 0.0


def physics_constants(
    airframe: Airframe,
    dt: float,
    integrator: str = "semi_implicit_euler",
    drag=(0.0, 0.0, 0.0),
    gravity: float = GRAVITY,
    max_angular_speed: float = 0.0,
    angular_damping: float = 0.0,
) -> PhysicsConstants:
    """:class:`PhysicsConstants` of an :class:`~torchquad.airframe.Airframe` (validated)."""
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    if not dt > 0:
        raise ValueError(f"dt must be > 0 s, got {dt!r}")
    inertia = airframe.inertia_tensor(dtype=torch.float64)
    inv = torch.linalg.inv(inertia)
    return PhysicsConstants(
        mass=float(airframe.mass),
        inertia=tuple(float(x) for x in inertia.flatten()),
        inertia_inv=tuple(float(x) for x in inv.flatten()),
        drag=tuple(float(d) for d in drag),
        dt=float(dt),
        integrator=integrator,
        gravity=float(gravity),
        max_angular_speed=float(max_angular_speed),
        angular_damping=float(angular_damping),
    )


def state_to_soa(state: RigidBodyState) -> torch.Tensor:
    """Pack a :class:`RigidBodyState` into one ``[13, N]`` tensor (rows p, q, v, ω)."""
    return torch.cat(tuple(state), dim=-1).T.contiguous()


def soa_to_state(soa: torch.Tensor) -> RigidBodyState:
    """Unpack a ``[13, N]`` tensor into a :class:`RigidBodyState` of contiguous ``[N, k]`` tensors."""
    t = soa.T
    return RigidBodyState(
        t[:, 0:3].contiguous(), t[:, 3:7].contiguous(), t[:, 7:10].contiguous(), t[:, 10:13].contiguous()
    )


def _mv(m: tuple, x, y, z):
    """``M @ (x, y, z)`` for a row-major 9-tuple of floats; zero entries are skipped."""
    out = []
    for r in range(3):
        acc = None
        for c, comp in enumerate((x, y, z)):
            k = m[3 * r + c]
            if k == 0.0:
                continue
            acc = comp * k if acc is None else acc + comp * k
        out.append(torch.zeros_like(x) if acc is None else acc)
    return out


def rotation_components(qw, qx, qy, qz):
    """Row-major entries of ``R(q)`` (body → world) from quaternion components (unit norm assumed)."""
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    return (
        1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
        2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
        2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy),
    )


def rotate_inverse_components(q, x, y, z):
    """``R(q)ᵀ (x, y, z)`` (world → body) for quaternion components ``q = (w, x, y, z)``."""
    r = rotation_components(*q)
    return (r[0] * x + r[3] * y + r[6] * z, r[1] * x + r[4] * y + r[7] * z, r[2] * x + r[5] * y + r[8] * z)


def _derivatives_soa(q, v, w, thrust, torque, c: PhysicsConstants, mass_scale, inertia_scale, wind):
    qw, qx, qy, qz = q
    vx, vy, vz = v
    wx, wy, wz = w
    r = rotation_components(qw, qx, qy, qz)
    inv_m = 1.0 / c.mass if mass_scale is None else (1.0 / c.mass) / mass_scale
    if any(d != 0.0 for d in c.drag):
        ax_, ay_, az_ = (vx, vy, vz) if wind is None else (vx - wind[0], vy - wind[1], vz - wind[2])
        bx = r[0] * ax_ + r[3] * ay_ + r[6] * az_
        by = r[1] * ax_ + r[4] * ay_ + r[7] * az_
        bz = r[2] * ax_ + r[5] * ay_ + r[8] * az_
        fb = [None, None, thrust]
        for i, (d, b) in enumerate(zip(c.drag, (bx, by, bz))):
            if d != 0.0:
                fb[i] = -d * b if fb[i] is None else fb[i] - d * b
        acc = []
        for row in range(3):
            a = None
            for col in range(3):
                if fb[col] is not None:
                    t = r[3 * row + col] * fb[col]
                    a = t if a is None else a + t
            acc.append(a * inv_m)
        ax, ay, az = acc
    else:
        f = thrust * inv_m
        ax, ay, az = r[2] * f, r[5] * f, r[8] * f
    az = az - c.gravity
    hx, hy, hz = _mv(c.inertia, wx, wy, wz)
    if inertia_scale is not None:
        hx, hy, hz = hx * inertia_scale, hy * inertia_scale, hz * inertia_scale
    rx = torque[0] - (wy * hz - wz * hy)
    ry = torque[1] - (wz * hx - wx * hz)
    rz = torque[2] - (wx * hy - wy * hx)
    alpha = _mv(c.inertia_inv, rx, ry, rz)
    if inertia_scale is not None:
        alpha = [a / inertia_scale for a in alpha]
    return (ax, ay, az), tuple(alpha)


def _limit_soa(w, c: PhysicsConstants):
    wx, wy, wz = w
    if c.angular_damping > 0.0:
        k = 1.0 / (1.0 + c.dt * c.angular_damping)
        wx, wy, wz = wx * k, wy * k, wz * k
    if c.max_angular_speed > 0.0:
        speed = torch.sqrt(wx * wx + wy * wy + wz * wz)
        f = c.max_angular_speed / speed.clamp_min(c.max_angular_speed)
        wx, wy, wz = wx * f, wy * f, wz * f
    return wx, wy, wz


def _normalize_soa(qw, qx, qy, qz):
    norm = torch.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    ok = norm > 1e-12
    inv = 1.0 / norm.clamp_min(1e-12)
    return (torch.where(ok, qw * inv, 1.0), torch.where(ok, qx * inv, 0.0),
            torch.where(ok, qy * inv, 0.0), torch.where(ok, qz * inv, 0.0))


def step_components(
    state: tuple,
    thrust: torch.Tensor,
    torque: tuple,
    c: PhysicsConstants,
    mass_scale: torch.Tensor | None = None,
    inertia_scale: torch.Tensor | None = None,
    wind: tuple | None = None,
) -> tuple:
    """One :func:`step` in structure-of-arrays form.

    Args:
        state: 13 ``[N]`` tensors ``(px, py, pz, qw, qx, qy, qz, vx, vy, vz, wx, wy, wz)`` (frames and units
            as :class:`RigidBodyState`).
        thrust: ``[N]`` collective thrust along body +z, N (the body force is ``(0, 0, thrust)``).
        torque: 3 ``[N]`` body moments, N·m.
        c: :class:`PhysicsConstants`.
        mass_scale / inertia_scale: optional ``[N]`` multipliers of the nominal mass / inertia tensor.
        wind: optional 3 ``[N]`` world-frame wind velocities, m/s (acts only through ``c.drag``).

    Returns the new state as 13 ``[N]`` tensors (orientation renormalised, ``|ω|`` limited as in :func:`step`).
    """
    p, q, v, w = state[0:3], state[3:7], state[7:10], state[10:13]
    dt = c.dt
    args = (thrust, torque, c, mass_scale, inertia_scale, wind)
    if c.integrator == "semi_implicit_euler":
        acc, alpha = _derivatives_soa(q, v, w, *args)
        v = tuple(vi + ai * dt for vi, ai in zip(v, acc))
        w = _limit_soa(tuple(wi + ai * dt for wi, ai in zip(w, alpha)), c)  # bound before turning
        p = tuple(pi + vi * dt for pi, vi in zip(p, v))
        hx, hy, hz = (0.5 * dt) * w[0], (0.5 * dt) * w[1], (0.5 * dt) * w[2]
        angle = torch.sqrt(hx * hx + hy * hy + hz * hz)
        ca = torch.cos(angle)
        s = torch.where(angle > 1e-6, torch.sin(angle) / angle.clamp_min(1e-6), 1.0 - angle * angle / 6.0)
        bx, by, bz = hx * s, hy * s, hz * s
        qw, qx, qy, qz = q
        q = (qw * ca - qx * bx - qy * by - qz * bz,
             qw * bx + qx * ca + qy * bz - qz * by,
             qw * by - qx * bz + qy * ca + qz * bx,
             qw * bz + qx * by - qy * bx + qz * ca)
    elif c.integrator == "rk4":
        def deriv(q_, v_, w_):
            acc_, alpha_ = _derivatives_soa(q_, v_, w_, *args)
            qw_, qx_, qy_, qz_ = q_
            wx_, wy_, wz_ = w_
            q_dot = (-0.5 * (qx_ * wx_ + qy_ * wy_ + qz_ * wz_),
                     0.5 * (qw_ * wx_ + qy_ * wz_ - qz_ * wy_),
                     0.5 * (qw_ * wy_ - qx_ * wz_ + qz_ * wx_),
                     0.5 * (qw_ * wz_ + qx_ * wy_ - qy_ * wx_))
            return v_, q_dot, acc_, alpha_

        def add(x, k, h):
            return tuple(xi + h * ki for xi, ki in zip(x, k))

        k1 = deriv(q, v, w)
        k2 = deriv(add(q, k1[1], 0.5 * dt), add(v, k1[2], 0.5 * dt), add(w, k1[3], 0.5 * dt))
        k3 = deriv(add(q, k2[1], 0.5 * dt), add(v, k2[2], 0.5 * dt), add(w, k2[3], 0.5 * dt))
        k4 = deriv(add(q, k3[1], dt), add(v, k3[2], dt), add(w, k3[3], dt))
        sixth = dt / 6.0

        def comb(x, j):
            return tuple(x[i] + sixth * (k1[j][i] + 2.0 * k2[j][i] + 2.0 * k3[j][i] + k4[j][i])
                         for i in range(len(x)))

        p, q, v, w = comb(p, 0), comb(q, 1), comb(v, 2), _limit_soa(comb(w, 3), c)
    else:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {c.integrator!r}")
    return (*p, *_normalize_soa(*q), *v, *w)


def rollout_soa(
    state: torch.Tensor,
    thrust: torch.Tensor,
    torque: torch.Tensor,
    c: PhysicsConstants,
    substeps: int = 1,
    mass_scale: torch.Tensor | None = None,
    inertia_scale: torch.Tensor | None = None,
    wind: torch.Tensor | None = None,
) -> torch.Tensor:
    """``substeps`` :func:`step_components` under a constant wrench on a packed ``[13, N]`` state.

    ``thrust [N]``, ``torque [3, N]``, ``wind [3, N]`` or ``None``. Returns a new ``[13, N]`` tensor. Compile
    it with ``torch.compile(rollout_soa, dynamic=False)``; ``substeps`` unrolls into one fused loop.
    """
    s = tuple(state.unbind(0))
    tq = tuple(torque.unbind(0))
    wd = None if wind is None else tuple(wind.unbind(0))
    for _ in range(substeps):
        s = step_components(s, thrust, tq, c, mass_scale, inertia_scale, wd)
    return torch.stack(s, 0)
