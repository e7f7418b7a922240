"""Pure tensor kernels behind :class:`~torchquad.envs.PointToPointEnv`.

Built once per config by :func:`make_kernels` (every option is a Python constant baked into them, so
``torch.compile(..., dynamic=False)`` specialises and fuses each into a few vectorised loops):

* ``step(st, action, rng)``: clamp → actuator effects → wrench → ``decimation`` physics substeps →
  observation → reward terms → dones → goal shifts, for all ``N`` envs at once.
* ``reset(st, mask, rng, start_count, prev)``: draw a new episode for the envs in ``mask`` and blend it
  into the state with ``torch.where`` (no boolean indexing, no host sync). With ``prev`` (the outputs of
  ``step``) it also blends the root outputs of ``step_and_maybe_reset`` exactly as TorchRL's generic
  ``_update_during_reset`` would.
* ``step_and_reset``: both in one kernel (the env's ``step_and_maybe_reset`` fast path).

The env calls them through ``step_packed`` / ``reset_packed`` / ``fused_packed``, whose inputs and outputs
are a few big tensors (see "packing" below): the per-call cost of a compiled graph grows with the number
of tensors it takes and returns.

State ``st`` is a dict of structure-of-arrays tensors (components in rows, envs in columns):
``state [13, N]`` (p, q (w,x,y,z), v world, ω body), ``goal [3, N]``, ``count [N]`` (int64),
``ep [K, N]`` (running sums of the K = len(REWARD_TERM_NAMES) reward terms), and, only when the effect is on, ``mass_scale``,
``inertia_scale``, ``ttw``, ``moment``, ``bias`` (``[N]``), ``wind_mean``, ``wind_gust`` (``[3, N]``),
``motor`` (``[4, N]``, the lagged (F, τ) wrench), ``fault_step``, ``fault_rotor`` (``[N]``, int64).

Outputs are structure-of-arrays too (``[k, N]`` or ``[N]``) except the observation, ``[N, 12]``: strided
accesses slow inductor's vectorised CPU loops, so the env hands the rest to TorchRL as transposed views
rather than copying them. Masks cross every kernel boundary as 0/1 floats (``mask``, ``flags`` rows
terminated, truncated, done, goal_reached): inductor's CPU code loads and stores ``bool`` buffers one byte
at a time, which made the kernels ~3x slower; the env converts the whole flag block to ``bool`` in one op.

Randomness: ``rng`` is either a ``[K, N]`` block of U[0, 1) draws made by the env from its own
``torch.Generator`` (eager kernels) or ``(keys, iota)``: two int32 keys drawn from that generator per call
and ``arange(N)``, from which the kernel hashes its uniforms (:func:`hash_uniform`; compiled kernels,
where this is ~6x cheaper than ``torch.rand``). Either way the kernel reads its rows in a fixed order
(normals by Box–Muller) and results depend only on the seed; the two modes give different streams.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import torch

from .. import dynamics
from .config import PointToPointConfig

# the per-step reward terms, in the order of ("info", "reward_terms")[..., k]
REWARD_TERM_NAMES = ("lin_vel", "ang_vel", "distance_to_goal", "goal_reached", "precision")
NUM_TERMS = len(REWARD_TERM_NAMES)

__all__ = ["Kernels", "make_kernels", "observation_components"]


_HASH_MUL = 0x45D9F3B  # multiplier of the 32-bit integer hash (T. Mueller's "hash32"), < 2^31


def _hash32(x: torch.Tensor) -> torch.Tensor:
    """A bijective 32-bit integer mix on ``int32`` tensors (bit patterns; products wrap mod 2^32)."""
    x = x ^ ((x >> 16) & 0xFFFF)
    x = x * _HASH_MUL
    x = x ^ ((x >> 16) & 0xFFFF)
    x = x * _HASH_MUL
    return x ^ ((x >> 16) & 0xFFFF)


def _hash_row(keys: torch.Tensor, iota: torch.Tensor, row: int) -> torch.Tensor:
    counter = iota + row * iota.shape[0]
    return _hash32(_hash32(counter ^ keys[0]) ^ keys[1])


def hash_uniform(keys: torch.Tensor, iota: torch.Tensor, row: int) -> torch.Tensor:
    """Row ``row`` of a counter-based U[0, 1) stream: ``[N]`` floats (24 bits) from ``keys`` (``[2]``
    int32, drawn from the env's generator per call) and ``iota = arange(N)`` (int32). Row ``r`` of env ``i``
    hashes the counter ``r·N + i`` through two keyed rounds, so every (call, row, env) gets its own value."""
    x = _hash_row(keys, iota, row)
    return ((x >> 8) & 0xFFFFFF).to(torch.float32) * (1.0 / 16777216.0)


def hash_uniform_pair(keys: torch.Tensor, iota: torch.Tensor, row: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Two ``[N]`` U[0, 1) rows of 16 bits each (the two halves of one hash): half the cost of two
    :func:`hash_uniform` rows, for positions, where 2^-16 of the box (61 µm for 4 m) is plenty."""
    x = _hash_row(keys, iota, row)
    scale = 1.0 / 65536.0
    return ((x >> 16) & 0xFFFF).to(torch.float32) * scale, (x & 0xFFFF).to(torch.float32) * scale


class _Draws:
    """Sequential reader of U[0, 1) rows: from a ``[K, N]`` block (eager kernels: ``torch.rand``) or from
    the counter-based hash stream ``(keys, iota)`` starting at row ``first_row`` (compiled kernels: the
    numbers are made inside the fused loop instead of by ~3 ns/number Mersenne Twister calls)."""

    def __init__(self, rng, expected: int, first_row: int = 0):
        self.rng, self.expected, self.first_row, self.i = rng, expected, first_row, 0
        if isinstance(rng, torch.Tensor):
            assert rng.shape[0] == expected, f"draw block has {rng.shape[0]} rows, kernel needs {expected}"
        else:
            assert expected == 0 or rng is not None, "kernel needs random draws"

    def uniform(self, k: int, coarse: bool = False) -> list:
        """``k`` rows; ``coarse`` rows may have 16-bit resolution (hashed stream: two rows per hash)."""
        if isinstance(self.rng, torch.Tensor):
            rows = [self.rng[self.i + j] for j in range(k)]
        else:
            keys, iota = self.rng
            row = self.first_row + self.i  # row numbers stay unique: a pair uses one of its two numbers
            if coarse:
                rows = [u for j in range(0, k, 2) for u in hash_uniform_pair(keys, iota, row + j)][:k]
            else:
                rows = [hash_uniform(keys, iota, row + j) for j in range(k)]
        self.i += k
        return rows

    def normal(self, k: int) -> list:
        """``k`` standard normals from ``2·ceil(k/2)`` rows (Box–Muller, both branches)."""
        out = []
        for _ in range((k + 1) // 2):
            u1, u2 = self.uniform(2)
            r = torch.sqrt(-2.0 * torch.log1p(-u1))  # 1 - u1 in (0, 1]: finite, |z| <= 5.8
            theta = (2.0 * math.pi) * u2
            out += [r * torch.cos(theta), r * torch.sin(theta)]
        return out[:k]

    def done(self) -> None:
        assert self.i == self.expected, f"kernel consumed {self.i} draw rows, expected {self.expected}"


def _f(mask: torch.Tensor) -> torch.Tensor:
    return torch.where(mask, 1.0, 0.0)


def _rows(x) -> list:
    """A list of ``[N]`` rows from a row, a ``[k, N]`` tensor or a list of rows."""
    if isinstance(x, (list, tuple)):
        return list(x)
    return [x] if x.ndim == 1 else list(x.unbind(0))


def _n_normal_rows(k: int) -> int:
    return 2 * ((k + 1) // 2)


def _lerp(lo: float, hi: float, u):
    return lo + (hi - lo) * u


def _cos_sin(x):
    if isinstance(x, (int, float)):
        return math.cos(x), math.sin(x)
    return torch.cos(x), torch.sin(x)


def _quat_from_euler(roll, pitch, yaw):
    """Components of :func:`torchquad.frames.quat_from_euler_xyz` (floats or tensors)."""
    cr, sr = _cos_sin(0.5 * roll)
    cp, sp = _cos_sin(0.5 * pitch)
    cy, sy = _cos_sin(0.5 * yaw)
    return (
        cy * cr * cp + sy * sr * sp,
        cy * sr * cp - sy * cr * sp,
        cy * cr * sp + sy * sr * cp,
        sy * cr * cp - cy * sr * sp,
    )


def observation_components(p, q, v, w, goal):
    """The 12 observation components (each ``[N]``): ``R(q)ᵀ v | ω | R(q)ᵀ (0,0,-1) | R(q)ᵀ (goal - p)``.

    Also returns the world-frame offset to the goal (3 components) used by the reward.
    """
    r = dynamics.rotation_components(*q)

    def inv(x, y, z):
        return (r[0] * x + r[3] * y + r[6] * z, r[1] * x + r[4] * y + r[7] * z, r[2] * x + r[5] * y + r[8] * z)

    d = (goal[0] - p[0], goal[1] - p[1], goal[2] - p[2])
    obs = (*inv(*v), *w, -r[6], -r[7], -r[8], *inv(*d))
    return obs, d


@dataclass(frozen=True)
class Kernels:
    """The kernels of one config. ``*_packed`` work on packed blocks (see :func:`make_kernels`); each
    ``*_layout`` is ``({name: (start, stop, rows)} float, {…} int64)`` for the blocks it returns."""

    step: Callable
    reset: Callable
    step_and_reset: Callable
    step_packed: Callable
    reset_packed: Callable
    fused_packed: Callable
    commanded_wrench: Callable
    unpack: Callable
    pack: Callable
    state_layout: tuple
    step_layout: tuple
    reset_layout: tuple
    fused_layout: tuple
    step_draws: int  # rows of U[0,1) consumed by one step
    reset_draws: int  # rows consumed by one reset
    state_keys: tuple  # keys of the state dict


def make_kernels(cfg: PointToPointConfig, mixer: torch.Tensor, mixer_inv: torch.Tensor) -> Kernels:
    """Build the step and reset kernels of a config (see module docstring)."""
    fx = cfg.effects
    rw = cfg.reward
    af = cfg.airframe
    phys = dynamics.physics_constants(
        af, cfg.physics_dt, cfg.integrator, drag=fx.drag, gravity=cfg.gravity,
        max_angular_speed=cfg.max_angular_speed, angular_damping=cfg.angular_damping,
    )
    step_dt = cfg.step_dt
    max_steps = cfg.max_episode_steps
    nominal_mass = float(af.mass)
    gravity = float(cfg.gravity)
    body_rand = fx.randomizes_body
    ttw_rand = fx.thrust_to_weight_range != (1.0, 1.0)
    moment_rand = fx.moment_scale_range != (1.0, 1.0)
    bias_on = fx.thrust_bias_range != (1.0, 1.0)
    noise_on = fx.thrust_noise_std > 0
    wind_on = fx.wind_enabled
    wind_decay = math.exp(-step_dt / fx.wind_gust_tau)
    wind_kick = fx.wind_gust_std * math.sqrt(1.0 - wind_decay * wind_decay)
    lag_alpha = 1.0 - math.exp(-cfg.physics_dt / fx.motor_time_constant) if fx.motor_time_constant > 0 else 0.0
    failure_on = fx.rotor_failure_prob > 0
    num_rotors = af.num_rotors
    mix = [[float(x) for x in row] for row in mixer.double().tolist()]  # [4][R]
    mix_inv = [[float(x) for x in row] for row in mixer_inv.double().tolist()]  # [R][4]
    shift_every = max(1, int(round(cfg.goal_shift_interval_s / step_dt))) if cfg.goal_shift_interval_s > 0 else 0
    shifts = shift_every > 0 or cfg.waypoints
    # Rejection sampling of goals: ``tries`` vectorised candidates, the first far-enough one wins.
    tries = 8 if cfg.min_start_goal_distance > 0 else 1
    min_d2 = cfg.min_start_goal_distance ** 2
    random_start = cfg.start_mode == "random"
    yaw_lo, yaw_hi = cfg.start_yaw_range
    random_yaw = yaw_lo != yaw_hi
    tilt_on = cfg.start_tilt_max > 0
    lin_std, ang_std = cfg.start_lin_vel_std, cfg.start_ang_vel_std
    zero_bad_actions = cfg.nonfinite_actions == "zero"
    report_info = cfg.report_info

    keys = ["state", "goal", "count", "ep"]
    if body_rand:
        keys += ["mass_scale", "inertia_scale"]
    if ttw_rand:
        keys.append("ttw")
    if moment_rand:
        keys.append("moment")
    if bias_on:
        keys.append("bias")
    if wind_on:
        keys += ["wind_mean", "wind_gust"]
    if lag_alpha > 0:
        keys.append("motor")
    if failure_on:
        keys += ["fault_step", "fault_rotor"]

    n_step_normals = int(noise_on) + 3 * int(wind_on)
    step_draws = _n_normal_rows(n_step_normals) + (3 * tries if shifts else 0)
    n_reset_normals = 3 * int(lin_std > 0) + 3 * int(ang_std > 0) + 3 * int(wind_on)
    reset_draws = (
        3 * int(random_start) + int(random_yaw) + 2 * int(tilt_on) + 3 * tries + _n_normal_rows(n_reset_normals)
        + 2 * int(body_rand) + int(ttw_rand) + int(moment_rand) + int(bias_on)
        + int(wind_on and fx.wind_random_direction) + 3 * int(failure_on)
    )

    def sample_goal(ref, yaw, u: list):
        """Goal components for all envs from ``3·tries`` uniform rows ``u``: ``tries`` candidates, the first
        one at least ``min_d`` from ``ref`` wins (the last one if none is)."""
        cands = []
        for t in range(tries):
            ut = u[3 * t:3 * t + 3]
            if cfg.goal_mode == "world":
                box = (cfg.goal_x_range, cfg.goal_y_range, cfg.goal_z_range)
                cands.append([_lerp(lo, hi, ui) for (lo, hi), ui in zip(box, ut)])
            else:
                box = (cfg.goal_offset_x_range, cfg.goal_offset_y_range, cfg.goal_offset_z_range)
                ox, oy, oz = (_lerp(lo, hi, ui) for (lo, hi), ui in zip(box, ut))
                c, s = _cos_sin(yaw)
                gz = (ref[2] + oz).clamp(cfg.min_height + 0.2, cfg.max_height - 0.2)
                cands.append([ref[0] + (c * ox - s * oy), ref[1] + (s * ox + c * oy), gz])
        goal = cands[-1]
        for cand in reversed(cands[:-1]):
            d2 = sum((ci - ri) * (ci - ri) for ci, ri in zip(cand, ref))
            ok = d2 >= min_d2
            goal = [torch.where(ok, ci, gi) for ci, gi in zip(cand, goal)]
        return goal

    # ------------------------------------------------------------------------------------ step
    def commanded_wrench(st: dict, action: torch.Tensor, noise):
        """``(thrust [N], [τx, τy, τz])`` from a clamped ``[N, 4]`` action, before the motor lag.

        ``noise``: ``[N]`` standard normals for the thrust noise (``None`` when it is off).
        """
        a0, a1, a2, a3 = action.unbind(-1)
        ttw = st["ttw"] if ttw_rand else af.thrust_to_weight
        ms = st["moment"] if moment_rand else af.moment_scale
        thrust = ttw * (nominal_mass * gravity) * ((a0 + 1.0) * 0.5)
        torque = [ms * a1, ms * a2, ms * a3]
        if bias_on:
            thrust = thrust * st["bias"]
        if noise_on:
            thrust = thrust * (1.0 + fx.thrust_noise_std * noise).clamp_min(0.0)
        if failure_on:
            # allocate the wrench to rotors (pseudo-inverse mixer), weaken the failed rotor, mix back
            fault_step, fault_rotor = st["fault_step"], st["fault_rotor"]
            failed = (fault_step >= 0) & (st["count"] >= fault_step)
            wrench = [thrust, *torque]
            rotor = []
            for r in range(num_rotors):
                f = sum(mix_inv[r][j] * wrench[j] for j in range(4))
                scale = torch.where(failed & (fault_rotor == r), fx.rotor_failure_thrust, 1.0)
                rotor.append(f * scale)
            wrench = [sum(mix[i][r] * rotor[r] for r in range(num_rotors)) for i in range(4)]
            thrust, torque = wrench[0], wrench[1:]
        return thrust, torque

    def step(st: dict, action: torch.Tensor, rng):
        dr = _Draws(rng, step_draws)
        out = {}
        finite = torch.isfinite(action)
        if zero_bad_actions:
            action = torch.where(finite, action, 0.0)
        else:
            out["all_finite"] = torch.where(finite, 1.0, 0.0).amin()  # 1.0 or 0.0: bool buffers are slow
        normals = dr.normal(n_step_normals) if n_step_normals else []
        thrust, torque = commanded_wrench(st, action.clamp(-1.0, 1.0), normals.pop(0) if noise_on else None)
        count = st["count"]
        new = dict(st)
        wind = None
        if wind_on:
            gust = [wind_decay * g + wind_kick * n for g, n in zip(st["wind_gust"].unbind(0), normals[:3])]
            new["wind_gust"] = gust
            wind = [m + g for m, g in zip(st["wind_mean"].unbind(0), gust)]
        ms_scale = st["mass_scale"] if body_rand else None
        in_scale = st["inertia_scale"] if body_rand else None
        s = tuple(st["state"].unbind(0))
        if lag_alpha > 0:
            # first-order lag per physics substep: applied += (1 - e^(-dt/T)) (commanded - applied)
            applied = list(st["motor"].unbind(0))
            cmd = [thrust, *torque]
            for _ in range(cfg.decimation):
                applied = [m + lag_alpha * (c - m) for m, c in zip(applied, cmd)]
                s = dynamics.step_components(s, applied[0], applied[1:], phys, ms_scale, in_scale, wind)
            new["motor"] = applied
        else:
            for _ in range(cfg.decimation):
                s = dynamics.step_components(s, thrust, torque, phys, ms_scale, in_scale, wind)
        count = count + 1
        p, q, v, w = s[0:3], s[3:7], s[7:10], s[10:13]
        goal = st["goal"].unbind(0)
        obs, d = observation_components(p, q, v, w, goal)
        distance = torch.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        speed_sq = obs[0] * obs[0] + obs[1] * obs[1] + obs[2] * obs[2]
        ang_sq = obs[3] * obs[3] + obs[4] * obs[4] + obs[5] * obs[5]
        reached = (distance < rw.goal_radius) & (speed_sq < rw.goal_speed ** 2)
        terms = [
            (step_dt * rw.lin_vel) * speed_sq,
            (step_dt * rw.ang_vel) * ang_sq,
            (step_dt * rw.distance) * (1.0 - torch.tanh(distance * (1.0 / rw.distance_scale))),
            torch.where(reached, step_dt * rw.goal_bonus, 0.0),
            ((step_dt * rw.precision) * (1.0 - torch.tanh(distance * (1.0 / rw.precision_scale)))
             if rw.precision != 0.0 else torch.zeros_like(distance)),
        ]
        reward = sum(terms[1:], terms[0])  # left to right, as the terms are listed
        ep = [e + t for e, t in zip(st["ep"].unbind(0), terms)]
        terminated = (p[2] < cfg.min_height) | (p[2] > cfg.max_height)
        truncated = (count >= max_steps) & ~terminated
        new_goal = goal
        if shifts:
            shift = None
            if shift_every:
                shift = count % shift_every == 0
            if cfg.waypoints:
                shift = reached if shift is None else shift | reached
            cand = sample_goal(p, 0.0, dr.uniform(3 * tries, coarse=True))
            new_goal = [torch.where(shift, c, g) for c, g in zip(cand, goal)]
            # the observation shows the goal the next action must fly to (reward and info: the old one)
            obs = (*obs[:9], *observation_components(p, q, v, w, new_goal)[0][9:])
        dr.done()
        new.update(state=list(s), goal=list(new_goal), count=count, ep=ep)
        out.update(
            observation=torch.stack(obs, -1),
            reward=reward,
            # terminated, truncated, done, goal_reached as 0/1 floats (see module docstring)
            flags=[_f(terminated), _f(truncated), _f(terminated | truncated), _f(reached)],
        )
        if report_info:
            out.update(
                position=list(p),
                goal=list(goal),  # the goal this step was rewarded against
                distance=distance,
                reward_terms=terms,
                episode_reward_terms=ep,
                episode_length=count,
            )
        return new, out

    # ------------------------------------------------------------------------------------ reset
    def reset(st: dict, mask: torch.Tensor, rng, start_count: torch.Tensor | None, prev: dict | None):
        dr = _Draws(rng, reset_draws, first_row=step_draws)
        m = mask > 0.5  # mask: [N] 0/1 floats
        # positions (start, goal candidates) in one go: 16-bit uniforms, two per hash on the hashed stream
        u = dr.uniform(3 * int(random_start) + 3 * tries, coarse=True)
        if random_start:
            box = (cfg.start_x_range, cfg.start_y_range, cfg.start_z_range)
            start = [_lerp(lo, hi, ui) for (lo, hi), ui in zip(box, u[:3])]
            u = u[3:]
        else:
            start = [float(c) for c in cfg.fixed_start]
        yaw = _lerp(yaw_lo, yaw_hi, dr.uniform(1)[0]) if random_yaw else float(yaw_lo)
        if tilt_on:
            u_phi, u_tilt = dr.uniform(2)
            phi, tilt = (2.0 * math.pi) * u_phi, cfg.start_tilt_max * u_tilt
            roll, pitch = tilt * torch.cos(phi), tilt * torch.sin(phi)
        else:
            roll = pitch = 0.0
        quat = _quat_from_euler(roll, pitch, yaw)
        goal_new = sample_goal(start, yaw, u)
        normals = dr.normal(n_reset_normals) if n_reset_normals else []
        lin = [lin_std * normals.pop(0) for _ in range(3)] if lin_std > 0 else [0.0] * 3
        ang = [ang_std * normals.pop(0) for _ in range(3)] if ang_std > 0 else [0.0] * 3
        old = _rows(st["state"])
        fresh = (*start, *quat, *lin, *ang)
        state = [torch.where(m, f, o) for f, o in zip(fresh, old)]
        goal = [torch.where(m, g, o) for g, o in zip(goal_new, _rows(st["goal"]))]
        count = torch.where(m, 0 if start_count is None else start_count, st["count"])
        ep = [torch.where(m, 0.0, e) for e in _rows(st["ep"])]
        new = dict(st)
        new.update(state=state, goal=goal, count=count, ep=ep)
        if body_rand:
            new["mass_scale"] = torch.where(m, _lerp(*fx.mass_range, dr.uniform(1)[0]), st["mass_scale"])
            new["inertia_scale"] = torch.where(m, _lerp(*fx.inertia_range, dr.uniform(1)[0]), st["inertia_scale"])
        if ttw_rand:
            new["ttw"] = torch.where(m, af.thrust_to_weight * _lerp(*fx.thrust_to_weight_range, dr.uniform(1)[0]),
                                     st["ttw"])
        if moment_rand:
            new["moment"] = torch.where(m, af.moment_scale * _lerp(*fx.moment_scale_range, dr.uniform(1)[0]),
                                        st["moment"])
        if bias_on:
            new["bias"] = torch.where(m, _lerp(*fx.thrust_bias_range, dr.uniform(1)[0]), st["bias"])
        if wind_on:
            mx, my, mz = (float(c) for c in fx.wind_mean)
            if fx.wind_random_direction:
                psi = (2.0 * math.pi) * dr.uniform(1)[0]
                c, s_ = torch.cos(psi), torch.sin(psi)
                mean = (c * mx - s_ * my, s_ * mx + c * my, mz)
            else:
                mean = (mx, my, mz)
            new["wind_mean"] = [torch.where(m, a, o) for a, o in zip(mean, _rows(st["wind_mean"]))]
            # start the OU gust in its stationary law
            gust = [fx.wind_gust_std * normals.pop(0) for _ in range(3)]
            new["wind_gust"] = [torch.where(m, a, o) for a, o in zip(gust, _rows(st["wind_gust"]))]
        if lag_alpha > 0:
            hover = nominal_mass * gravity * (new["mass_scale"] if body_rand else 1.0)
            old_motor = _rows(st["motor"])
            new["motor"] = [torch.where(m, hover, old_motor[0])] + [torch.where(m, 0.0, o) for o in old_motor[1:]]
        if failure_on:
            u_fail, u_at, u_rotor = dr.uniform(3)
            at = (u_at * max_steps).floor().to(torch.int64).clamp_max(max_steps - 1)
            rotor = (u_rotor * num_rotors).floor().to(torch.int64).clamp_max(num_rotors - 1)
            fault = torch.where(u_fail < fx.rotor_failure_prob, at, -1)
            new["fault_step"] = torch.where(m, fault, st["fault_step"])
            new["fault_rotor"] = torch.where(m, rotor, st["fault_rotor"])
        dr.done()
        p, q, v, w = state[0:3], state[3:7], state[7:10], state[10:13]
        obs, d = observation_components(p, q, v, w, goal)
        obs = torch.stack(obs, -1)
        zero = torch.zeros_like(mask)
        reached = zero if prev is None else torch.where(m, 0.0, prev["flags"][3])
        out = {"observation": obs if prev is None else torch.where(m.unsqueeze(-1), obs, prev["observation"]),
               "flags": [zero, zero, zero, reached]}  # terminated, truncated, done, goal_reached
        if report_info:
            distance = torch.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            out.update(position=list(p), episode_reward_terms=ep, episode_length=count)
            if prev is None:
                out.update(goal=goal, distance=distance, reward_terms=[zero] * NUM_TERMS)
            else:
                out.update(goal=[torch.where(m, g, pg) for g, pg in zip(goal, prev["goal"])],
                           distance=torch.where(m, distance, prev["distance"]),
                           reward_terms=[torch.where(m, 0.0, t) for t in prev["reward_terms"]])
        return new, out

    # ------------------------------------------------------------------------------------ fused
    def step_and_reset(st: dict, action: torch.Tensor, rng):
        """``step`` then ``reset`` of the envs it finished (``step_and_maybe_reset`` in one kernel).

        Returns ``(state, step outputs, root outputs)``; the root outputs include the action with the
        reset rows zeroed, as TorchRL's partial reset pads it.
        """
        step_rows = reset_rows = rng
        if isinstance(rng, torch.Tensor):  # a block: split it; a hash stream: rows are numbered anyway
            step_rows = None if step_draws == 0 else rng[:step_draws]
            reset_rows = None if reset_draws == 0 else rng[step_draws:]
        new, out = step(st, action, step_rows)
        done = out["flags"][2]
        new, root = reset(new, done, reset_rows, None, out)
        root["action"] = torch.where(done.unsqueeze(-1) > 0.5, 0.0, action)
        return new, out, root

    # ------------------------------------------------------------------------------------ packing
    # Kernel I/O is a handful of big tensors: every float input row in one [R, N] block, every int64 row in
    # another, and the outputs likewise (new state rows first, then output rows, then the flag rows), so a
    # compiled call allocates ~5 buffers instead of ~50 (Python-side overhead, not arithmetic, dominated).
    fsizes = dict(state=13, goal=3, ep=NUM_TERMS, mass_scale=1, inertia_scale=1, ttw=1, moment=1, bias=1, wind_mean=3,
                  wind_gust=3, motor=4)
    isizes = dict(count=1, fault_step=1, fault_rotor=1)
    fkeys = tuple(k for k in keys if k in fsizes)
    ikeys = tuple(k for k in keys if k in isizes)
    out_f = (("position", 3), ("goal", 3), ("distance", 1), ("reward_terms", NUM_TERMS),
             ("episode_reward_terms", NUM_TERMS)) if report_info else ()
    out_i = (("episode_length", 1),) if report_info else ()

    def layout(blocks):
        """``{name: (start, stop, rows)}`` of consecutive blocks ``(prefix, [(key, rows)])``."""
        table, i = {}, 0
        for prefix, items in blocks:
            for key, n in items:
                table[prefix + key] = (i, i + n, n)
                i += n
        return table, i

    f_state = [(k, fsizes[k]) for k in fkeys]
    i_state = [(k, isizes[k]) for k in ikeys]
    state_layout = (layout([("", f_state)])[0], layout([("", i_state)])[0])
    step_layout = (
        layout([("", f_state), ("next.", (("reward", 1),) + out_f), ("next.", (("flags", 4),))])[0],
        layout([("", i_state), ("next.", out_i)])[0],
    )
    reset_layout = (layout([("", f_state), ("root.", out_f), ("root.", (("flags", 4),))])[0],
                    layout([("", i_state), ("root.", out_i)])[0])
    fused_layout = (
        layout([("", f_state), ("next.", (("reward", 1),) + out_f), ("root.", out_f),
                ("next.", (("flags", 4),)), ("root.", (("flags", 4),))])[0],
        layout([("", i_state), ("next.", out_i), ("root.", out_i)])[0],
    )

    def unpack(f_block: torch.Tensor, i_block: torch.Tensor) -> dict:
        st = {}
        for block, table in zip((f_block, i_block), state_layout):
            for key, (a, b, n) in table.items():
                st[key] = block[a] if n == 1 else block[a:b]
        return st

    def pack(tables, parts: dict):
        """One ``[R, N]`` tensor per dtype from ``parts`` (``{name: row or rows}``) in layout order."""
        return tuple(torch.stack([row for key in table for row in _rows(parts[key])], 0) for table in tables)

    def prefixed(prefix, d):
        return {prefix + k: v for k, v in d.items()}

    def step_packed(f_block, i_block, action, rng):
        new, out = step(unpack(f_block, i_block), action, rng)
        obs, bad = out.pop("observation"), out.pop("all_finite", None)
        return (*pack(step_layout, {**new, **prefixed("next.", out)}), obs, bad)

    def reset_packed(f_block, i_block, mask, rng, start_count):
        new, out = reset(unpack(f_block, i_block), mask, rng, start_count, None)
        obs = out.pop("observation")
        return (*pack(reset_layout, {**new, **prefixed("root.", out)}), obs)

    def fused_packed(f_block, i_block, action, rng):
        new, out, root = step_and_reset(unpack(f_block, i_block), action, rng)
        obs, bad, root_obs, root_action = (out.pop("observation"), out.pop("all_finite", None),
                                          root.pop("observation"), root.pop("action"))
        f, i = pack(fused_layout, {**new, **prefixed("next.", out), **prefixed("root.", root)})
        return f, i, obs, root_obs, root_action, bad

    return Kernels(step=step, reset=reset, step_and_reset=step_and_reset, step_packed=step_packed,
                   reset_packed=reset_packed, fused_packed=fused_packed, commanded_wrench=commanded_wrench,
                   unpack=unpack, pack=pack, state_layout=state_layout, step_layout=step_layout,
                   reset_layout=reset_layout, fused_layout=fused_layout, step_draws=step_draws, reset_draws=reset_draws, state_keys=tuple(keys))
