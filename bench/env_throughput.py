"""Throughput of the point-to-point env: physics alone vs TorchRL ``step_and_maybe_reset``.

For each batch size it times, with repeats and medians:

* physics alone, the env's decimation (2 substeps of 10 ms) in one call, counted in drone-steps/s (each
  physics substep of one drone is a drone-step): the reference ``dynamics.rollout_substeps`` (``[N, 3]``
  tensors) eager, and the structure-of-arrays ``dynamics.rollout_soa`` the env uses, eager and compiled;
* the whole env through TorchRL's ``step_and_maybe_reset`` (what a collector calls), in env-steps/s:
  eager (``compile_physics=False``) and ``compile_physics=True``, with its fused fast path and, with
  ``--generic``, forced through TorchRL's generic step + partial-reset path.

Compile times (first call, tracing + inductor; inductor caches compiled code on disk, so a second run of the
script reports much less: ``--cold`` uses a fresh cache to time a first-ever compile) are printed separately.

    python bench/env_throughput.py            # sizes 1, 256, 4096, 16384
    python bench/env_throughput.py --quick    # 256 and 4096, fewer repeats (< 2 min)

Numbers depend on the machine and on other load (this project's CI box has 2 cores shared by several
developers): the header states CPU, cores, versions and thread count. Keep ``--threads 1`` on a busy
2-core box: with another process running, 2 threads can be 20-60x slower (OpenMP spinning).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", type=int, nargs="+", default=None, help="batch sizes (default 1 256 4096 16384)")
    p.add_argument("--quick", action="store_true", help="sizes 256 and 4096, 3 repeats: under 2 minutes")
    p.add_argument("--threads", type=int, default=1, help="torch.set_num_threads (default 1)")
    p.add_argument("--repeats", type=int, default=None, help="timed repeats per cell (default 7, quick 3)")
    p.add_argument("--seconds", type=float, default=None, help="target seconds per repeat (default 0.25)")
    p.add_argument("--no-compile", action="store_true", help="skip the compiled columns")
    p.add_argument("--generic", action="store_true", help="also time TorchRL's generic path, compiled")
    p.add_argument("--cold", action="store_true", help="fresh inductor cache: time first-ever compiles")
    p.add_argument("--json", type=Path, default=None, help="also write the results (medians and minima) here")
    args = p.parse_args(argv)
    if args.sizes is None:
        args.sizes = [256, 4096] if args.quick else [1, 256, 4096, 16384]
    if args.repeats is None:
        args.repeats = 3 if args.quick else 7
    if args.seconds is None:
        args.seconds = 0.15 if args.quick else 0.25
    return args


ARGS = parse_args() if __name__ == "__main__" else None
if ARGS is not None and ARGS.cold:  # must precede importing torch
    os.environ["TORCHINDUCTOR_CACHE_DIR"] = tempfile.mkdtemp(prefix="inductor_cold_")

import torch  # noqa: E402

from _machine import machine_line  # noqa: E402
from torchquad import dynamics  # noqa: E402
from torchquad.envs import PointToPointConfig, PointToPointEnv  # noqa: E402


def time_per_call(fn, repeats: int, seconds: float) -> tuple[float, float]:
    """``(median, min)`` seconds per call over ``repeats`` repeats of ~``seconds`` each (after a warm-up)."""
    fn()
    t = time.perf_counter()
    calls = 0
    while time.perf_counter() - t < min(0.05, seconds / 4) or calls < 2:
        fn()
        calls += 1
    per = (time.perf_counter() - t) / calls
    n = max(1, int(seconds / per))
    samples = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(n):
            fn()
        samples.append((time.perf_counter() - t) / n)
    return statistics.median(samples), min(samples)


def physics_cases(n: int, cfg: PointToPointConfig, compile_: bool):
    """``{name: (callable, first-call seconds or None)}`` for the physics-only columns."""
    af = cfg.airframe
    g = torch.Generator().manual_seed(0)
    q = torch.nn.functional.normalize(torch.randn(n, 4, generator=g), dim=-1)
    state = dynamics.RigidBodyState(torch.randn(n, 3, generator=g), q, torch.randn(n, 3, generator=g),
                                    torch.randn(n, 3, generator=g))
    thrust = torch.full((n, 1), af.mass * cfg.gravity)
    torque = 1e-3 * torch.randn(n, 3, generator=g)
    force = torch.cat((torch.zeros(n, 2), thrust), -1)
    params = dynamics.body_params(af)
    common = dict(max_angular_speed=cfg.max_angular_speed, angular_damping=cfg.angular_damping)
    c = dynamics.physics_constants(af, cfg.physics_dt, cfg.integrator, gravity=cfg.gravity, **common)
    soa, f1, t3 = dynamics.state_to_soa(state), thrust[:, 0].contiguous(), torque.T.contiguous()
    cases = {
        "reference": (lambda: dynamics.rollout_substeps(state, force, torque, params, cfg.physics_dt,
                                                        cfg.decimation, cfg.integrator, gravity=cfg.gravity,
                                                        **common), None),
        "soa_eager": (lambda: dynamics.rollout_soa(soa, f1, t3, c, cfg.decimation), None),
    }
    if compile_:
        torch._dynamo.reset()  # one compile per size, not a recompile chain
        # the physics graph is small: inductor's default realisation suits it (the env's kernels realise
        # more to keep their compile time down, see PointToPointEnv.COMPILE_OPTIONS)
        fn = torch.compile(dynamics.rollout_soa, dynamic=False, fullgraph=True,
                           options={"cpp.enable_tiling_heuristics": False})
        t = time.perf_counter()
        fn(soa, f1, t3, c, cfg.decimation)
        cases["soa_compiled"] = (lambda: fn(soa, f1, t3, c, cfg.decimation), time.perf_counter() - t)
    return cases


def env_case(n: int, cfg: PointToPointConfig, compile_: bool, fast_path: bool = True):
    """``(callable, first-call seconds)`` for one ``step_and_maybe_reset`` of an ``n``-env env."""
    env = PointToPointEnv(cfg.replace(num_envs=n, compile_physics=compile_), seed=0)
    env._fast_path = fast_path
    g = torch.Generator().manual_seed(1)
    actions = [torch.randn(n, 4, generator=g) * 0.5 for _ in range(8)]  # a policy's spread, cheap to feed
    state = {"td": env.reset(), "i": 0}

    def step():
        td = state["td"]
        td.set("action", actions[state["i"] % len(actions)])
        state["i"] += 1
        _, state["td"] = env.step_and_maybe_reset(td)

    t = time.perf_counter()
    step()
    return step, time.perf_counter() - t


def fmt_rate(x: float) -> str:
    if x >= 1e6:
        return f"{x / 1e6:.2f} M"
    if x >= 1e3:
        return f"{x / 1e3:.1f} k"
    return f"{x:.0f}"


def main(args) -> dict:
    torch.set_num_threads(args.threads)
    cfg = PointToPointConfig()
    compile_ = not args.no_compile
    print(f"# torchquad env throughput\n\n{machine_line(args.threads)}, tensordict "
          f"{__import__('tensordict').__version__}; {args.repeats} repeats of ~{args.seconds:.2f} s, "
          f"median{' (min in --json)' if args.json else ''}; decimation {cfg.decimation} x {cfg.physics_dt * 1e3:.0f} ms substeps, "
          f"{cfg.integrator}; inductor cache {'fresh (--cold)' if args.cold else 'as found'}\n", flush=True)
    compile_times, results = [], {}
    for n in args.sizes:
        res = {}
        for name, (fn, first) in physics_cases(n, cfg, compile_).items():
            med, best = time_per_call(fn, args.repeats, args.seconds)
            res[f"physics_{name}"] = dict(median_s=med, min_s=best, drone_steps_per_s=n * cfg.decimation / med)
            if first is not None:
                compile_times.append((n, "physics (rollout_soa)", first))
        variants = [("env_eager", False, True)]
        if compile_:
            variants.append(("env_compiled", True, True))
            if args.generic:
                variants.append(("env_compiled_generic", True, False))
        for key, comp, fast in variants:
            fn, first = env_case(n, cfg, comp, fast)
            med, best = time_per_call(fn, args.repeats, args.seconds)
            res[key] = dict(median_s=med, min_s=best, env_steps_per_s=n / med)
            if comp:
                compile_times.append((n, "env " + ("fused step+reset" if fast else "step + reset kernels")
                                      + " (first step_and_maybe_reset)", first))
        results[n] = res
        print(f"  N={n}: done", file=sys.stderr, flush=True)

    head = ["num_envs", "physics eager, reference [N,3] (drone-steps/s)", "physics eager, SoA (drone-steps/s)"]
    if compile_:
        head.append("physics compiled, SoA (drone-steps/s)")
    head.append("env eager step_and_maybe_reset (env-steps/s)")
    if compile_:
        head.append("env compile_physics=True step_and_maybe_reset (env-steps/s)")
        if args.generic:
            head.append("same, TorchRL generic path (env-steps/s)")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for n, res in results.items():
        cells = [str(n)]
        for key in ("physics_reference", "physics_soa_eager", "physics_soa_compiled"):
            if key in res:
                cells.append(f"{fmt_rate(res[key]['drone_steps_per_s'])} ({res[key]['median_s'] * 1e6:.0f} µs)")
        for key in ("env_eager", "env_compiled", "env_compiled_generic"):
            if key in res:
                cells.append(f"{fmt_rate(res[key]['env_steps_per_s'])} ({res[key]['median_s'] * 1e3:.3f} ms)")
        print("| " + " | ".join(cells) + " |")
    if compile_times:
        print("\nCompile time (first call, s):\n")
        print("| num_envs | what | seconds |\n|---|---|---|")
        for n, what, sec in compile_times:
            print(f"| {n} | {what} | {sec:.1f} |")
    out = {"machine": machine_line(args.threads), "args": {k: str(v) for k, v in vars(args).items()},
           "results": results, "compile_s": compile_times}
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    t0 = time.perf_counter()
    main(ARGS)
    print(f"\n(total {time.perf_counter() - t0:.0f} s)")
