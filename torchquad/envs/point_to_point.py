"""The seed task as a batched TorchRL environment: fly a Crazyflie to a goal and hold it there.

One :class:`PointToPointEnv` simulates ``num_envs`` drones as one tensor operation per physics step.

Observation ``"observation"`` ``[N, 12]``, all body frame, in the paper's order:
``v_b (m/s) | ω_b (rad/s) | projected gravity (unit) | goal position in the body frame (m)``.

Action ``"action"`` ``[N, 4]`` in [-1, 1] (clamped): collective thrust ``F = TWR·m·g·(a0+1)/2`` along
body +z and body moments ``0.01·a[1:4]`` N·m (see :func:`torchquad.dynamics.seed_wrench`).

Reward: :class:`~torchquad.envs.config.RewardConfig`. Each term (already multiplied by ``step_dt``, in the
order of :attr:`PointToPointEnv.reward_term_names`) is reported per step under ``("info", "reward_terms")``
and summed over the running episode under ``("info", "episode_reward_terms")``.

Dones: ``terminated`` when ``z < min_height`` or ``z > max_height`` (crash / fly-away), ``truncated`` at the
time limit; ``done = terminated | truncated``. The env never auto-resets inside ``_step``: TorchRL's
``step_and_maybe_reset`` keeps the true terminal observation under ``("next", "observation")``.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from .. import dynamics
from ..dynamics import BodyParams, RigidBodyState
from ..frames import quat_from_euler_xyz
from .config import PointToPointConfig

__all__ = ["PointToPointEnv", "REWARD_TERM_NAMES"]

REWARD_TERM_NAMES = ("lin_vel", "ang_vel", "distance_to_goal", "goal_reached")


def _observe(position, orientation, linear_velocity, angular_velocity, goal):
    """The 12-value body-frame observation ``[N, 12]`` (see module docstring)."""
    w, x, y, z = orientation.unbind(-1)
    gravity_b = torch.stack((-2.0 * (x * z - w * y), -2.0 * (y * z + w * x), -(1.0 - 2.0 * (x * x + y * y))), -1)
    lin_vel_b = dynamics._rotate_inverse(orientation, linear_velocity)
    goal_b = dynamics._rotate_inverse(orientation, goal - position)  # = subtract_frame_transforms(p, q, goal)[0]
    return torch.cat((lin_vel_b, angular_velocity, gravity_b, goal_b), dim=-1)


class PointToPointEnv(EnvBase):
    """Batched point-to-point navigation (Isaac Lab's quadcopter task, rebuilt in torch).

    Args:
        config: a :class:`PointToPointConfig`; keyword arguments override its fields
            (e.g. ``PointToPointEnv(num_envs=256, device="cuda")``).
        seed: seeds the env's own ``torch.Generator`` (resets, noise); same seed → identical rollouts.
    """

    reward_term_names = REWARD_TERM_NAMES

    def __init__(self, config: PointToPointConfig | None = None, seed: int | None = 0, **overrides):
        config = (config or PointToPointConfig()).replace(**overrides) if overrides else (config or PointToPointConfig())
        self.config = config
        device = torch.device(config.device)
        super().__init__(batch_size=torch.Size([config.num_envs]), device=device)
        self.dtype = torch.float32
        n = config.num_envs
        self.num_envs = n
        self.step_dt = config.step_dt
        self.max_episode_steps = config.max_episode_steps
        self._generator = torch.Generator(device=device)
        self._generator.manual_seed(0 if seed is None else int(seed))
        self._make_specs()

        af = config.airframe
        fx = dict(dtype=self.dtype, device=device)
        self._nominal = dynamics.body_params(af, drag=config.effects.drag, **fx)
        self._mixer = af.mixer_matrix(**fx)
        self._mixer_inv = torch.linalg.pinv(self._mixer)
        # simulator state
        self.position = torch.zeros(n, 3, **fx)
        self.orientation = torch.zeros(n, 4, **fx)
        self.orientation[:, 0] = 1.0
        self.linear_velocity = torch.zeros(n, 3, **fx)
        self.angular_velocity = torch.zeros(n, 3, **fx)
        self.goal = torch.zeros(n, 3, **fx)
        self.step_count = torch.zeros(n, dtype=torch.long, device=device)
        self.episode_reward_terms = torch.zeros(n, len(REWARD_TERM_NAMES), **fx)
        # per-episode effect state (neutral values when the effect is off)
        self.mass_scale = torch.ones(n, 1, **fx)
        self.inertia_scale = torch.ones(n, 1, **fx)
        self.thrust_to_weight = torch.full((n, 1), af.thrust_to_weight, **fx)
        self.moment_scale = torch.full((n, 1), af.moment_scale, **fx)
        self.thrust_bias = torch.ones(n, 1, **fx)
        self.wind_mean = torch.tensor(config.effects.wind_mean, **fx).expand(n, 3).clone()
        self.wind_gust = torch.zeros(n, 3, **fx)
        self.motor_wrench = torch.zeros(n, 4, **fx)  # lagged (F_z, tau) actually applied
        self.fault_step = torch.full((n,), -1, dtype=torch.long, device=device)
        self.fault_rotor = torch.zeros(n, dtype=torch.long, device=device)
        self._first_reset = True
        self._physics = (
            torch.compile(dynamics.rollout_substeps, dynamic=False) if config.compile_physics
            else dynamics.rollout_substeps
        )

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        n, dev = self.batch_size, self.device
        shape = (*n, 1)
        obs = {"observation": Unbounded(shape=(*n, 12), dtype=torch.float32, device=dev)}
        if self.config.report_info:
            k = len(REWARD_TERM_NAMES)
            obs["info"] = Composite(
                position=Unbounded(shape=(*n, 3), device=dev),
                goal=Unbounded(shape=(*n, 3), device=dev),
                distance=Unbounded(shape=shape, device=dev),
                goal_reached=Categorical(2, shape=shape, dtype=torch.bool, device=dev),
                reward_terms=Unbounded(shape=(*n, k), device=dev),
                episode_reward_terms=Unbounded(shape=(*n, k), device=dev),
                episode_length=Unbounded(shape=shape, dtype=torch.long, device=dev),
                shape=n,
                device=dev,
            )
        self.observation_spec = Composite(obs, shape=n, device=dev)
        self.action_spec = Bounded(low=-1.0, high=1.0, shape=(*n, 4), dtype=torch.float32, device=dev)
        self.reward_spec = Unbounded(shape=shape, dtype=torch.float32, device=dev)
        self.done_spec = Composite(
            done=Categorical(2, shape=shape, dtype=torch.bool, device=dev),
            terminated=Categorical(2, shape=shape, dtype=torch.bool, device=dev),
            truncated=Categorical(2, shape=shape, dtype=torch.bool, device=dev),
            shape=n,
            device=dev,
        )

    # ------------------------------------------------------------------ seeding / RNG
    def _set_seed(self, seed: int | None):
        self._generator.manual_seed(0 if seed is None else int(seed))
        return seed

    def _rand(self, *shape) -> torch.Tensor:
        return torch.rand(*shape, generator=self._generator, device=self.device, dtype=self.dtype)

    def _randn(self, *shape) -> torch.Tensor:
        return torch.randn(*shape, generator=self._generator, device=self.device, dtype=self.dtype)

    def _uniform(self, ranges, n: int) -> torch.Tensor:
        """``[n, len(ranges)]`` samples, column ``j`` uniform in ``ranges[j]``."""
        r = torch.tensor(ranges, dtype=self.dtype, device=self.device)
        return r[:, 0] + (r[:, 1] - r[:, 0]) * self._rand(n, len(ranges))

    # ------------------------------------------------------------------ state access
    def get_state(self) -> dict[str, torch.Tensor]:
        """Copies of the simulator state: position, orientation (w,x,y,z), linear_velocity (world),
        angular_velocity (body), goal, step_count."""
        return {
            "position": self.position.clone(),
            "orientation": self.orientation.clone(),
            "linear_velocity": self.linear_velocity.clone(),
            "angular_velocity": self.angular_velocity.clone(),
            "goal": self.goal.clone(),
            "step_count": self.step_count.clone(),
        }

    def set_state(self, env_ids=None, **values: torch.Tensor) -> None:
        """Overwrite parts of the simulator state, e.g. ``set_state(position=p, goal=g)``.

        ``env_ids`` (index tensor or bool mask) selects rows; values are broadcast to them. Keys as in
        :meth:`get_state`. Orientations are normalised; non-finite values raise ``ValueError``.
        Call :meth:`observe` afterwards to read the matching observation.
        """
        allowed = ("position", "orientation", "linear_velocity", "angular_velocity", "goal", "step_count")
        idx = slice(None) if env_ids is None else env_ids
        for key, value in values.items():
            if key not in allowed:
                raise KeyError(f"unknown state key {key!r}; allowed: {allowed}")
            target = getattr(self, key)
            value = torch.as_tensor(value, device=self.device, dtype=target.dtype)
            if value.is_floating_point() and not torch.isfinite(value).all():
                raise ValueError(f"set_state: {key} contains NaN or inf")
            if key == "orientation":
                norm = torch.linalg.vector_norm(value, dim=-1, keepdim=True)
                if (norm < 1e-6).any():
                    raise ValueError("set_state: orientation has a zero-norm quaternion")
                value = value / norm
            target[idx] = value

    def observe(self) -> torch.Tensor:
        """The current observation ``[N, 12]`` computed from the simulator state."""
        return _observe(self.position, self.orientation, self.linear_velocity, self.angular_velocity, self.goal)

    # ------------------------------------------------------------------ resets
    def _sample_start_and_goal(self, n: int):
        cfg = self.config
        if cfg.start_mode == "fixed":
            start = torch.tensor(cfg.fixed_start, dtype=self.dtype, device=self.device).expand(n, 3)
        else:
            start = self._uniform((cfg.start_x_range, cfg.start_y_range, cfg.start_z_range), n)
        yaw = self._uniform((cfg.start_yaw_range,), n)[:, 0]
        if cfg.start_tilt_max > 0:
            # tilt axis uniform in the horizontal plane, angle uniform in [0, start_tilt_max]
            phi = 2 * math.pi * self._rand(n)
            tilt = cfg.start_tilt_max * self._rand(n)
            roll, pitch = tilt * torch.cos(phi), tilt * torch.sin(phi)
        else:
            roll = pitch = torch.zeros_like(yaw)
        orientation = quat_from_euler_xyz(roll, pitch, yaw)
        goal = self._sample_goal(start, yaw, n)
        return start, orientation, goal

    def _sample_goal(self, reference: torch.Tensor, yaw: torch.Tensor, n: int, tries: int = 8) -> torch.Tensor:
        """Goals for ``n`` envs, at least ``min_start_goal_distance`` from ``reference`` where possible
        (``tries`` vectorised candidates, first valid one wins; no host sync)."""
        cfg = self.config
        if cfg.goal_mode == "world":
            cand = self._uniform((cfg.goal_x_range, cfg.goal_y_range, cfg.goal_z_range), n * tries).view(tries, n, 3)
        else:
            off = self._uniform((cfg.goal_offset_x_range, cfg.goal_offset_y_range, cfg.goal_offset_z_range),
                                n * tries).view(tries, n, 3)
            c, s = torch.cos(yaw), torch.sin(yaw)
            world_off = torch.stack((c * off[..., 0] - s * off[..., 1], s * off[..., 0] + c * off[..., 1], off[..., 2]), -1)
            cand = reference + world_off
            cand[..., 2] = cand[..., 2].clamp(cfg.min_height + 0.2, cfg.max_height - 0.2)
        dist = torch.linalg.vector_norm(cand - reference, dim=-1)  # [tries, n]
        ok = dist >= cfg.min_start_goal_distance
        ok[-1] = True
        first = ok.to(torch.int8).argmax(dim=0)  # first valid candidate
        return cand.gather(0, first.view(1, n, 1).expand(1, n, 3))[0]

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        n = self.num_envs
        cfg = self.config
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").view(n)
        else:
            mask = torch.ones(n, dtype=torch.bool, device=self.device)
        m1 = mask.unsqueeze(-1)
        start, orientation, goal = self._sample_start_and_goal(n)
        self.position = torch.where(m1, start, self.position)
        self.orientation = torch.where(m1, orientation, self.orientation)
        lin = self._randn(n, 3) * cfg.start_lin_vel_std if cfg.start_lin_vel_std > 0 else torch.zeros_like(start)
        ang = self._randn(n, 3) * cfg.start_ang_vel_std if cfg.start_ang_vel_std > 0 else torch.zeros_like(start)
        self.linear_velocity = torch.where(m1, lin, self.linear_velocity)
        self.angular_velocity = torch.where(m1, ang, self.angular_velocity)
        self.goal = torch.where(m1, goal, self.goal)
        if self._first_reset and cfg.stagger_first_episode:
            # Isaac Lab spreads the first episode's counters over [0, T) so resets are staggered.
            start_count = torch.randint(0, self.max_episode_steps, (n,), generator=self._generator,
                                        device=self.device)
        else:
            start_count = torch.zeros(n, dtype=torch.long, device=self.device)
        self._first_reset = False
        self.step_count = torch.where(mask, start_count, self.step_count)
        self.episode_reward_terms = torch.where(m1, torch.zeros_like(self.episode_reward_terms),
                                                self.episode_reward_terms)
        self._reset_effects(mask)
        out = {"observation": self.observe()}
        zeros = torch.zeros(n, 1, dtype=torch.bool, device=self.device)
        out.update(done=zeros, terminated=zeros.clone(), truncated=zeros.clone())
        if cfg.report_info:
            out["info"] = self._info(self._distance(), torch.zeros_like(zeros),
                                     torch.zeros_like(self.episode_reward_terms))
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _reset_effects(self, mask: torch.Tensor) -> None:
        fx = self.config.effects
        n = self.num_envs
        m1 = mask.unsqueeze(-1)
        af = self.config.airframe

        def draw(rng):
            return self._uniform((rng,), n)

        if fx.randomizes_body:
            self.mass_scale = torch.where(m1, draw(fx.mass_range), self.mass_scale)
            self.inertia_scale = torch.where(m1, draw(fx.inertia_range), self.inertia_scale)
        if fx.thrust_to_weight_range != (1.0, 1.0):
            self.thrust_to_weight = torch.where(m1, af.thrust_to_weight * draw(fx.thrust_to_weight_range),
                                                self.thrust_to_weight)
        if fx.moment_scale_range != (1.0, 1.0):
            self.moment_scale = torch.where(m1, af.moment_scale * draw(fx.moment_scale_range), self.moment_scale)
        if fx.thrust_bias_range != (1.0, 1.0):
            self.thrust_bias = torch.where(m1, draw(fx.thrust_bias_range), self.thrust_bias)
        if fx.wind_enabled:
            mean = torch.tensor(fx.wind_mean, dtype=self.dtype, device=self.device).expand(n, 3)
            if fx.wind_random_direction:
                psi = 2 * math.pi * self._rand(n)
                c, s = torch.cos(psi), torch.sin(psi)
                mean = torch.stack((c * mean[:, 0] - s * mean[:, 1], s * mean[:, 0] + c * mean[:, 1], mean[:, 2]), -1)
            self.wind_mean = torch.where(m1, mean, self.wind_mean)
            gust = self._randn(n, 3) * fx.wind_gust_std  # start the OU process in its stationary law
            self.wind_gust = torch.where(m1, gust, self.wind_gust)
        if fx.motor_time_constant > 0:
            hover = torch.zeros(n, 4, dtype=self.dtype, device=self.device)
            hover[:, 0] = af.mass * self.config.gravity * self.mass_scale[:, 0]
            self.motor_wrench = torch.where(m1, hover, self.motor_wrench)
        if fx.rotor_failure_prob > 0:
            fails = self._rand(n) < fx.rotor_failure_prob
            at = torch.randint(0, self.max_episode_steps, (n,), generator=self._generator, device=self.device)
            rotor = torch.randint(0, af.num_rotors, (n,), generator=self._generator, device=self.device)
            self.fault_step = torch.where(mask, torch.where(fails, at, torch.full_like(at, -1)), self.fault_step)
            self.fault_rotor = torch.where(mask, rotor, self.fault_rotor)

    # ------------------------------------------------------------------ step
    def _body_params(self) -> BodyParams:
        if not self.config.effects.randomizes_body:
            return self._nominal
        nom = self._nominal
        mass = nom.mass * self.mass_scale
        s = self.inertia_scale.unsqueeze(-1)
        return BodyParams(mass, nom.inertia * s, nom.inertia_inv / s, nom.drag)

    def _commanded_wrench(self, action: torch.Tensor):
        """Body force and torque ``[N, 3]`` each from a clamped action, with actuator effects applied."""
        fx = self.config.effects
        cfg = self.config
        nominal_mass = cfg.airframe.mass
        thrust = self.thrust_to_weight * nominal_mass * cfg.gravity * (action[:, :1] + 1.0) * 0.5
        torque = self.moment_scale * action[:, 1:4]
        thrust = thrust * self.thrust_bias
        if fx.thrust_noise_std > 0:
            thrust = thrust * (1.0 + fx.thrust_noise_std * self._randn(self.num_envs, 1)).clamp_min(0.0)
        wrench = torch.cat((thrust, torque), dim=-1)
        if fx.rotor_failure_prob > 0:
            # allocate the wrench to rotors, weaken the failed rotor, and mix back
            rotor_f = wrench @ self._mixer_inv.T
            failed = (self.fault_step >= 0) & (self.step_count >= self.fault_step)
            onehot = torch.nn.functional.one_hot(self.fault_rotor, self.config.airframe.num_rotors).to(self.dtype)
            scale = 1.0 - onehot * (1.0 - fx.rotor_failure_thrust) * failed.unsqueeze(-1).to(self.dtype)
            wrench = (rotor_f * scale) @ self._mixer.T
        return wrench

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        cfg = self.config
        fx = cfg.effects
        action = tensordict.get("action")
        if action.shape != (self.num_envs, 4):
            raise ValueError(f"action must have shape ({self.num_envs}, 4), got {tuple(action.shape)}")
        finite = torch.isfinite(action)
        if cfg.nonfinite_actions == "error":
            torch._assert_async(finite.all(), "action contains NaN or inf (set nonfinite_actions='zero' to sanitise)")
        else:
            action = torch.where(finite, action, torch.zeros_like(action))
        action = action.clamp(-1.0, 1.0)
        wrench = self._commanded_wrench(action)
        params = self._body_params()
        wind = None
        if fx.wind_enabled:
            tau = fx.wind_gust_tau
            decay = math.exp(-self.step_dt / tau)
            self.wind_gust = decay * self.wind_gust + fx.wind_gust_std * math.sqrt(1 - decay * decay) * self._randn(
                self.num_envs, 3)
            wind = self.wind_mean + self.wind_gust
        state = RigidBodyState(self.position, self.orientation, self.linear_velocity, self.angular_velocity)
        common = dict(
            params=params, dt=cfg.physics_dt, integrator=cfg.integrator, wind_velocity=wind,
            gravity=cfg.gravity, max_angular_speed=cfg.max_angular_speed, angular_damping=cfg.angular_damping,
            use_drag=fx.drag_enabled,
        )
        if fx.motor_time_constant > 0:
            # first-order lag per physics substep: applied += (1 - e^(-dt/T)) (commanded - applied)
            alpha = 1.0 - math.exp(-cfg.physics_dt / fx.motor_time_constant)
            for _ in range(cfg.decimation):
                self.motor_wrench = self.motor_wrench + alpha * (wrench - self.motor_wrench)
                force, torque = self._split(self.motor_wrench)
                state = self._physics(state, force, torque, substeps=1, **common)
        else:
            force, torque = self._split(wrench)
            state = self._physics(state, force, torque, substeps=cfg.decimation, **common)
        self.position, self.orientation, self.linear_velocity, self.angular_velocity = state
        self.step_count = self.step_count + 1
        return self._post_step()

    @staticmethod
    def _split(wrench: torch.Tensor):
        zeros = torch.zeros_like(wrench[:, :2])
        return torch.cat((zeros, wrench[:, :1]), -1), wrench[:, 1:]

    def _distance(self) -> torch.Tensor:
        return torch.linalg.vector_norm(self.goal - self.position, dim=-1, keepdim=True)

    def _post_step(self) -> TensorDictBase:
        cfg, rw = self.config, self.config.reward
        obs = self.observe()
        lin_vel_b, ang_vel_b = obs[:, 0:3], obs[:, 3:6]
        distance = self._distance()
        speed_sq = (lin_vel_b * lin_vel_b).sum(-1, keepdim=True)
        reached = (distance < rw.goal_radius) & (speed_sq < rw.goal_speed**2)
        terms = self.step_dt * torch.cat(
            (
                rw.lin_vel * speed_sq,
                rw.ang_vel * (ang_vel_b * ang_vel_b).sum(-1, keepdim=True),
                rw.distance * (1.0 - torch.tanh(distance / rw.distance_scale)),
                rw.goal_bonus * reached.to(self.dtype),
            ),
            dim=-1,
        )
        reward = terms.sum(-1, keepdim=True)
        self.episode_reward_terms = self.episode_reward_terms + terms
        z = self.position[:, 2:3]
        terminated = (z < cfg.min_height) | (z > cfg.max_height)
        truncated = (self.step_count >= self.max_episode_steps).unsqueeze(-1) & ~terminated
        out = {
            "observation": obs,
            "reward": reward,
            "done": terminated | truncated,
            "terminated": terminated,
            "truncated": truncated,
        }
        if cfg.report_info:
            out["info"] = self._info(distance, reached, terms)
        self._maybe_shift_goal(reached)
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _maybe_shift_goal(self, reached: torch.Tensor) -> None:
        cfg = self.config
        shift = None
        if cfg.goal_shift_interval_s > 0:
            every = max(1, int(round(cfg.goal_shift_interval_s / self.step_dt)))
            shift = (self.step_count % every == 0).unsqueeze(-1)
        if cfg.waypoints:
            shift = reached if shift is None else shift | reached
        if shift is None:
            return
        yaw = torch.zeros(self.num_envs, dtype=self.dtype, device=self.device)
        new_goal = self._sample_goal(self.position, yaw, self.num_envs)
        self.goal = torch.where(shift, new_goal, self.goal)

    def _info(self, distance, reached, terms) -> dict:
        return {
            "position": self.position,
            "goal": self.goal,
            "distance": distance,
            "goal_reached": reached,
            "reward_terms": terms,
            "episode_reward_terms": self.episode_reward_terms,
            "episode_length": self.step_count.unsqueeze(-1),
        }
