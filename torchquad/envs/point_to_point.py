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

import types

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from . import _step_kernel
from .config import PointToPointConfig

__all__ = ["PointToPointEnv", "REWARD_TERM_NAMES"]

REWARD_TERM_NAMES = _step_kernel.REWARD_TERM_NAMES


def _td(source: dict, batch_size: torch.Size, device) -> TensorDict:
    """A TensorDict of tensors already known to have the right batch size and device (skips validation)."""
    if _NEW_UNSAFE is not None:
        return _NEW_UNSAFE(source, batch_size=batch_size, device=device)
    return TensorDict(source, batch_size=batch_size, device=device)


_NEW_UNSAFE = getattr(TensorDict, "_new_unsafe", None)  # private tensordict API: ~4x cheaper when present


class _StateView:
    """A public ``[N, k]`` (or ``[N]``) view of one structure-of-arrays buffer of the env.

    Reading gives a view (in-place edits write through); assigning copies the value in (broadcast).
    Effects that are off in the config have no buffer: reading gives the neutral value, assigning raises.
    """

    def __init__(self, key: str, rows=None, layout: str = "T", neutral=None):
        self.key, self.rows, self.layout, self.neutral = key, rows, layout, neutral

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, env, owner=None):
        if env is None:
            return self
        t = env._state_rows(self.key)
        if t is None:
            return self.neutral(env)
        if self.rows is not None:
            t = t[self.rows]
        if self.layout == "T":
            return t.T
        if self.layout == "col":
            return t.unsqueeze(-1)
        return t

    def __set__(self, env, value):
        if env._state_rows(self.key) is None:
            raise AttributeError(f"{self.name} cannot be set: the effect is off in this env's config")
        view = self.__get__(env)
        value = torch.as_tensor(value, dtype=view.dtype, device=view.device).expand(view.shape)
        env._f, env._i = env._f.clone(), env._i.clone()  # never write into a block an output may share
        self.__get__(env).copy_(value)


def _full(shape_fn, value_fn, dtype=torch.float32):
    def make(env):
        return torch.full(shape_fn(env), value_fn(env), dtype=dtype, device=env.device)
    return make


class PointToPointEnv(EnvBase):
    """Batched point-to-point navigation (Isaac Lab's quadcopter task, rebuilt in torch).

    Args:
        config: a :class:`PointToPointConfig`; keyword arguments override its fields
            (e.g. ``PointToPointEnv(num_envs=256, device="cuda")``).
        seed: seeds the env's own ``torch.Generator`` (resets, noise); same seed → identical rollouts.

    Performance: the whole control step (clamp → wrench → substeps → observation → reward → dones) is one
    pure function and the partial reset another (:mod:`torchquad.envs._step_kernel`), on a
    structure-of-arrays state. ``compile_physics=True`` compiles both with ``torch.compile`` (first call
    takes seconds; the kernels run under ``torch.no_grad()``). :meth:`step_and_maybe_reset` has a fused fast
    path (step, then reset of the done envs with ``torch.where``, no host sync) that returns exactly what
    TorchRL's generic implementation returns; it falls back to the generic one for anything unusual
    (hooks, partial steps, a preset ``"next"``, another device).

    Randomness: everything comes from the env's own ``torch.Generator`` (``seed``; :meth:`set_seed`), whose
    state alone determines what follows (``_generator.get_state()`` checkpoints it). Within
    :meth:`step_and_maybe_reset` the step draws, in one call, its randomness *and* that of the reset right
    after it, so TorchRL's generic path and the fused path consume the same numbers and return identical
    data; plain :meth:`step` / :meth:`reset` draw their own.
    Eager kernels use a ``torch.rand`` block; compiled ones draw two int32 keys and hash their uniforms
    inside the fused loop (:func:`torchquad.envs._step_kernel.hash_uniform`, far cheaper at large N). Both
    are reproducible from the seed, but eager and compiled envs produce different random streams.

    Outputs: ``observation`` is a contiguous ``[N, 12]`` tensor; the other ``[N, k]`` entries are views of
    the kernel's structure-of-arrays output block (transposed, so not contiguous: use ``reshape``, not
    ``view``, on them).

    State attributes (views, ``[N, k]``): ``position``, ``orientation`` (w, x, y, z), ``linear_velocity``
    (world), ``angular_velocity`` (body), ``goal``, ``step_count`` ``[N]``, ``episode_reward_terms``, and
    the per-episode effect state ``mass_scale``, ``inertia_scale``, ``thrust_to_weight``, ``moment_scale``,
    ``thrust_bias`` (``[N, 1]``), ``wind_mean``, ``wind_gust`` (``[N, 3]``), ``motor_wrench`` (``[N, 4]``,
    the lagged (F, τx, τy, τz) actually applied), ``fault_step``, ``fault_rotor`` (``[N]``).
    """

    reward_term_names = REWARD_TERM_NAMES

    position = _StateView("state", slice(0, 3))
    orientation = _StateView("state", slice(3, 7))
    linear_velocity = _StateView("state", slice(7, 10))
    angular_velocity = _StateView("state", slice(10, 13))
    goal = _StateView("goal")
    step_count = _StateView("count", layout="flat")
    episode_reward_terms = _StateView("ep")
    mass_scale = _StateView("mass_scale", layout="col", neutral=_full(lambda e: (e.num_envs, 1), lambda e: 1.0))
    inertia_scale = _StateView("inertia_scale", layout="col",
                               neutral=_full(lambda e: (e.num_envs, 1), lambda e: 1.0))
    thrust_to_weight = _StateView("ttw", layout="col", neutral=_full(
        lambda e: (e.num_envs, 1), lambda e: e.config.airframe.thrust_to_weight))
    moment_scale = _StateView("moment", layout="col", neutral=_full(
        lambda e: (e.num_envs, 1), lambda e: e.config.airframe.moment_scale))
    thrust_bias = _StateView("bias", layout="col", neutral=_full(lambda e: (e.num_envs, 1), lambda e: 1.0))
    wind_mean = _StateView("wind_mean", neutral=lambda e: torch.tensor(
        e.config.effects.wind_mean, dtype=e.dtype, device=e.device).expand(e.num_envs, 3).clone())
    wind_gust = _StateView("wind_gust", neutral=_full(lambda e: (e.num_envs, 3), lambda e: 0.0))
    motor_wrench = _StateView("motor", neutral=_full(lambda e: (e.num_envs, 4), lambda e: 0.0))
    fault_step = _StateView("fault_step", layout="flat",
                            neutral=_full(lambda e: (e.num_envs,), lambda e: -1, torch.long))
    fault_rotor = _StateView("fault_rotor", layout="flat",
                             neutral=_full(lambda e: (e.num_envs,), lambda e: 0, torch.long))

    _STATE_KEYS = ("position", "orientation", "linear_velocity", "angular_velocity", "goal", "step_count")

    def __init__(self, config: PointToPointConfig | None = None, seed: int | None = 0, **overrides):
        config = config or PointToPointConfig()
        if overrides:
            config = config.replace(**overrides)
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
        self._mixer = af.mixer_matrix(**fx)
        self._mixer_inv = torch.linalg.pinv(af.mixer_matrix(dtype=torch.float64)).to(**fx)
        self._kernels = _step_kernel.make_kernels(config, self._mixer, self._mixer_inv)
        self._f, self._i = self._initial_state()  # packed float / int64 state blocks (see _step_kernel)
        self._pending_reset_rng = None  # reset randomness drawn with the step, inside step_and_maybe_reset
        self._in_step_and_reset = False
        # see "Randomness" in the class docstring; the hashed stream numbers rows·N + env in int32
        rows = self._kernels.step_draws + self._kernels.reset_draws
        self._hash_rng = config.compile_physics and rows * n < 2 ** 31
        self._iota = torch.arange(n, dtype=torch.int32, device=device)
        self._first_reset = True
        self._compiled: dict = {}
        self._fast_path = True  # False forces TorchRL's generic step_and_maybe_reset (tests compare the two)

    def _initial_state(self) -> tuple[torch.Tensor, torch.Tensor]:
        n, cfg, fx = self.num_envs, self.config, self.config.effects
        f = dict(dtype=self.dtype, device=self.device)
        state = torch.zeros(13, n, **f)
        state[3] = 1.0
        st = {"state": state, "goal": torch.zeros(3, n, **f),
              "count": torch.zeros(n, dtype=torch.long, device=self.device), "ep": torch.zeros(len(REWARD_TERM_NAMES), n, **f)}
        af = cfg.airframe
        init = {
            "mass_scale": lambda: torch.ones(n, **f),
            "inertia_scale": lambda: torch.ones(n, **f),
            "ttw": lambda: torch.full((n,), af.thrust_to_weight, **f),
            "moment": lambda: torch.full((n,), af.moment_scale, **f),
            "bias": lambda: torch.ones(n, **f),
            "wind_mean": lambda: torch.tensor(fx.wind_mean, **f).unsqueeze(-1).expand(3, n).contiguous(),
            "wind_gust": lambda: torch.zeros(3, n, **f),
            "motor": lambda: torch.zeros(4, n, **f),
            "fault_step": lambda: torch.full((n,), -1, dtype=torch.long, device=self.device),
            "fault_rotor": lambda: torch.zeros(n, dtype=torch.long, device=self.device),
        }
        for key in self._kernels.state_keys:
            if key not in st:
                st[key] = init[key]()
        return self._kernels.pack(self._kernels.state_layout, st)

    def _state_rows(self, key: str):
        """Rows of state ``key`` in the packed blocks (``[k, N]`` or ``[N]`` view), ``None`` if absent."""
        for block, table in zip((self._f, self._i), self._kernels.state_layout):
            if key in table:
                a, b, n = table[key]
                return block[a] if n == 1 else block[a:b]
        return None

    @property
    def _st(self) -> dict:
        """The state as ``{key: rows}`` views of the packed blocks."""
        return self._kernels.unpack(self._f, self._i)

    def _commit(self, f_out: torch.Tensor, i_out: torch.Tensor) -> None:
        """Take the state rows of a kernel's output blocks as the new state."""
        nf, ni = (sum(n for _, _, n in t.values()) for t in self._kernels.state_layout)
        self._f, self._i = f_out[:nf], i_out[:ni]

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
        self._pending_reset_rng = None
        return seed

    def _draw(self, rows: int):
        """The randomness of one kernel call needing ``rows`` rows of uniforms: a ``[rows, N]`` block from
        the env's generator, or ``(keys, iota)`` for the hashed stream; ``None`` if ``rows == 0``."""
        if rows == 0:
            return None
        if self._hash_rng:
            keys = torch.randint(-(2 ** 31), 2 ** 31 - 1, (2,), generator=self._generator, device=self.device,
                                 dtype=torch.int32)
            return keys, self._iota
        return torch.rand(rows, self.num_envs, generator=self._generator, device=self.device, dtype=self.dtype)

    def _split_rng(self, rng):
        """``(step part, reset part)`` of the randomness drawn for a step."""
        k = self._kernels
        if rng is None or not isinstance(rng, torch.Tensor):
            return (rng if k.step_draws else None), (rng if k.reset_draws else None)
        return (rng[: k.step_draws] if k.step_draws else None), (rng[k.step_draws:] if k.reset_draws else None)

    # ------------------------------------------------------------------ kernels
    # inductor options of the compiled kernels (CPU code generation; ignored on CUDA):
    # * the kernels read the [N, 4] action and write the [N, 12] observation with strided accesses, and
    #   inductor's tiling heuristic then refuses to vectorise the whole fused loop (it counts every strided
    #   access of every fused node): ~3x slower;
    # * realising every intermediate with more than 10 ops instead of 50 cuts the cold compile of the fused
    #   kernel from 1.5-3 min to ~25 s (inductor re-lowers inlined expression trees for each consumer) at
    #   no cost in speed.
    COMPILE_OPTIONS = {"cpp.enable_tiling_heuristics": False, "realize_cpu_opcount_threshold": 10}

    def _kernel(self, name: str):
        """The step or reset kernel, compiled on first use when ``compile_physics`` is set."""
        fn = self._compiled.get(name)
        if fn is None:
            fn = getattr(self._kernels, name)
            if self.config.compile_physics:
                # a private copy of the code object: dynamo caches compiled graphs per code object, and the
                # kernels of every env share one, so many envs would hit its recompile limit (and silently
                # run eagerly); identical graphs still come from inductor's on-disk cache
                fn = types.FunctionType(fn.__code__.replace(), fn.__globals__, fn.__name__, fn.__defaults__,
                                        fn.__closure__)
                compiled = torch.compile(fn, dynamic=False, fullgraph=True, options=self.COMPILE_OPTIONS)

                def fn(*args, _compiled=compiled):
                    with torch.no_grad():
                        return _compiled(*args)
            self._compiled[name] = fn
        return fn

    # ------------------------------------------------------------------ state access
    def get_state(self) -> dict[str, torch.Tensor]:
        """Copies of the simulator state: position, orientation (w,x,y,z), linear_velocity (world),
        angular_velocity (body), goal, step_count."""
        return {key: getattr(self, key).clone(memory_format=torch.contiguous_format) for key in self._STATE_KEYS}

    def set_state(self, env_ids=None, **values: torch.Tensor) -> None:
        """Overwrite parts of the simulator state, e.g. ``set_state(position=p, goal=g)``.

        ``env_ids`` (index tensor or bool mask) selects rows; values are broadcast to them. Keys as in
        :meth:`get_state`. Orientations are normalised; non-finite values and zero-norm quaternions raise
        ``ValueError`` (and nothing is changed). Call :meth:`observe` afterwards to read the matching observation.
        """
        idx = slice(None) if env_ids is None else env_ids
        if isinstance(idx, torch.Tensor):
            idx = idx.to(self.device)
        staged = {}
        for key, value in values.items():
            if key not in self._STATE_KEYS:
                raise KeyError(f"unknown state key {key!r}; allowed: {self._STATE_KEYS}")
            target = getattr(self, key).clone()
            value = torch.as_tensor(value, device=self.device, dtype=target.dtype)
            if value.is_floating_point() and not torch.isfinite(value).all():
                raise ValueError(f"set_state: {key} contains NaN or inf")
            if key == "orientation":
                norm = torch.linalg.vector_norm(value, dim=-1, keepdim=True)
                if (norm < 1e-6).any():
                    raise ValueError("set_state: orientation has a zero-norm quaternion")
                value = value / norm
            target[idx] = value
            staged[key] = target
        for key, target in staged.items():
            setattr(self, key, target)

    def observe(self) -> torch.Tensor:
        """The current observation ``[N, 12]`` computed from the simulator state."""
        st = self._st
        s = st["state"].unbind(0)
        obs, _ = _step_kernel.observation_components(s[0:3], s[3:7], s[7:10], s[10:13], st["goal"].unbind(0))
        return torch.stack(obs, -1)

    # ------------------------------------------------------------------ resets
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        n = self.num_envs
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(n).to(device=self.device, dtype=self.dtype)
        else:
            mask = torch.ones(n, dtype=self.dtype, device=self.device)
        rng, self._pending_reset_rng = self._pending_reset_rng, None
        if rng is None:
            rng = self._draw(self._kernels.reset_draws)
        if self._first_reset:
            start_count = None
            if self.config.stagger_first_episode:
                # Isaac Lab spreads the first episode's counters over [0, T) so resets are staggered.
                start_count = torch.randint(0, self.max_episode_steps, (n,), generator=self._generator,
                                            device=self.device)
            self._first_reset = False
            fn = self._kernels.reset_packed  # once: eager
        else:
            fn = self._kernel("reset_packed")
            start_count = None
        f, i, obs = fn(self._f, self._i, mask, rng, start_count)
        self._commit(f, i)
        return self._output_td(self._split_outputs(self._kernels.reset_layout, f, i), "root.", obs)

    # ------------------------------------------------------------------ step
    def _checked_action(self, tensordict: TensorDictBase) -> torch.Tensor:
        action = tensordict.get("action")
        if action.shape != (self.num_envs, 4):
            raise ValueError(f"action must have shape ({self.num_envs}, 4), got {tuple(action.shape)}")
        return action.to(device=self.device, dtype=self.dtype).contiguous()

    def _run_step(self, action: torch.Tensor) -> tuple:
        """Advance the state by one control step; returns the step kernel's packed outputs."""
        k = self._kernels
        # inside step_and_maybe_reset, also draw the randomness of the reset that may follow (as the fused
        # path does), so both paths consume the generator identically
        rows = k.step_draws + (k.reset_draws if self._in_step_and_reset else 0)
        step_rng, reset_rng = self._split_rng(self._draw(rows))
        f, i, obs, bad = self._kernel("step_packed")(self._f, self._i, action, step_rng)
        self._check_action_ok(bad)
        self._commit(f, i)
        if self._in_step_and_reset:
            self._pending_reset_rng = reset_rng
        return f, i, obs

    @staticmethod
    def _check_action_ok(all_finite: torch.Tensor | None) -> None:
        if all_finite is not None:  # a 0-d float, 1.0 when every action entry is finite
            # RuntimeError here on CPU (before the state is committed); a device-side assert on CUDA
            torch._assert_async(all_finite, "action contains NaN or inf (set nonfinite_actions='zero' to sanitise)")

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        f, i, obs = self._run_step(self._checked_action(tensordict))
        return self._output_td(self._split_outputs(self._kernels.step_layout, f, i), "next.", obs)

    _INFO_KEYS = ("position", "goal", "distance", "goal_reached", "reward_terms", "episode_reward_terms",
                  "episode_length")

    def _split_outputs(self, layout: tuple, f: torch.Tensor, i: torch.Tensor) -> dict:
        """``{name: [N, k] view}`` of every block of a kernel's packed outputs (two ``split`` calls), plus
        ``{prefix + "flags"}`` as four bool ``[N, 1]`` views (terminated, truncated, done, goal_reached)."""
        parts = {}
        for block, table in zip((f, i), layout):
            parts.update(zip(table, block.T.split([n for _, _, n in table.values()], dim=1)))
        flag_keys = [k for k in layout[0] if k.endswith("flags")]
        a, b = layout[0][flag_keys[0]][0], layout[0][flag_keys[-1]][1]  # flag rows are adjacent
        flags = f[a:b].bool().T.split(1, dim=1)  # .bool(): one cheap op; `!= 0` is ~8x slower on CPU
        for j, key in enumerate(flag_keys):
            parts[key] = flags[4 * j:4 * j + 4]
        return parts

    def _output_td(self, parts: dict, prefix: str, obs: torch.Tensor) -> TensorDictBase:
        """The TensorDict of the outputs named ``prefix + key`` (see :meth:`_split_outputs`)."""
        terminated, truncated, done, reached = parts[prefix + "flags"]
        d = {"observation": obs, "done": done, "terminated": terminated, "truncated": truncated}
        if prefix == "next.":
            d["reward"] = parts["next.reward"]
        if self.config.report_info:
            info = {k: parts[prefix + k] for k in self._INFO_KEYS if k != "goal_reached"}
            info["goal_reached"] = reached
            d["info"] = _td(info, self.batch_size, self.device)
        return _td(d, self.batch_size, self.device)

    # ------------------------------------------------------------------ fused step + partial reset
    def _fast_path_ok(self, tensordict: TensorDictBase) -> bool:
        cls = type(self)
        return (
            self._fast_path
            and cls._step is PointToPointEnv._step
            and cls._reset is PointToPointEnv._reset
            and type(tensordict) is TensorDict
            and tensordict.device == self.device
            and tensordict.batch_size == self.batch_size
            and "_step" not in tensordict.keys()
            and "next" not in tensordict.keys()
            and self._post_step_mdp_hooks is None
            and not self.__dict__.get("_torchrl_native_autoreset", False)
            and not self.run_type_checks
        )

    def _step_and_maybe_reset(self, tensordict: TensorDictBase) -> tuple[TensorDictBase, TensorDictBase]:
        """:meth:`EnvBase.step_and_maybe_reset` without its generic overhead: one kernel steps all envs and
        resets the ones that finished (``torch.where``, no host sync); two TensorDicts. Returns exactly
        what the generic implementation returns (tested); falls back to it when :meth:`_fast_path_ok` is
        false."""
        if not self._fast_path_ok(tensordict):
            self._in_step_and_reset = True
            try:
                return super()._step_and_maybe_reset(tensordict)
            finally:  # the pre-drawn reset randomness never outlives the call: the generator state is all
                self._in_step_and_reset = False
                self._pending_reset_rng = None
        action = self._checked_action(tensordict)
        k = self._kernels
        rng = self._draw(k.step_draws + k.reset_draws)
        f, i, obs, root_obs, root_action, bad = self._kernel("fused_packed")(self._f, self._i, action, rng)
        self._check_action_ok(bad)
        self._commit(f, i)
        self._pending_reset_rng = None
        self._first_reset = False
        parts = self._split_outputs(k.fused_layout, f, i)
        tensordict.set("next", self._output_td(parts, "next.", obs))
        root = self._step_mdp(tensordict)
        reset_td = self._output_td(parts, "root.", root_obs)
        if action is tensordict.get("action"):  # else (converted dtype/device) padded below like the rest
            reset_td.set("action", root_action)
        # TorchRL's partial reset pads the root entries that the reset does not produce (policy outputs)
        # with zeros in the reset rows: do the same so both paths return identical data.
        extra = root.exclude(*reset_td.keys())
        if not extra.is_empty():
            done = parts["next.flags"][2]
            reset_td.update(extra.apply(lambda x: torch.where(done.view(-1, *(1,) * (x.ndim - 1)), 0, x)))
        root.update(reset_td)
        return tensordict, root
