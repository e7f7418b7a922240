"""Time to held-goal success: train presets from scratch and measure when they get there.

For each preset and seed this trains with the recipe exactly as a user would (``recipes.ppo_navigation``),
evaluating the deterministic policy every ``--eval-interval`` iterations on ``--eval-episodes`` fresh
episodes of the seed's start/goal distribution (the recipe's evaluation; off the training clock), and
prints per seed: training wall-clock and env steps to the first evaluation with ≥ 90 % and ≥ 95 %
held-goal success and to median final distance ≤ 2 cm, plus the final success, median and 95th-percentile
final distance, steady-state offset, hover drift, overshoot and time to first reach; then medians over
seeds and the ratio between presets measured in this one run.

    python bench/time_to_success.py                       # fast preset, 5 seeds + paper preset, 1 seed
    python bench/time_to_success.py --presets fast --seeds 0 1 --budget-s 40

Numbers depend on the machine and on other load: the header states CPU, cores and thread count.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


from _machine import machine_line  # noqa: E402

from recipes.ppo_navigation.config import make_config  # noqa: E402
from recipes.ppo_navigation.train import main  # noqa: E402


def first_reaching(evals: list[dict], key: str, predicate) -> tuple[float | None, int | None]:
    for e in evals:
        if predicate(e[key]):
            return e["train_time_s"], e["frames"]
    return None, None


def run_one(preset: str, seed: int, args) -> dict:
    overrides = [
        f"preset={preset}", f"seed={seed}", f"threads={args.threads}",
        f"eval.interval={args.eval_interval[preset]}", f"eval.episodes={args.eval_episodes}",
        "eval.final=false", "logger.progress_bar=false", "logger.backend=", "checkpoint_interval=0",
        f"run_dir={args.out / f'{preset}-seed{seed}'}", "resume=false",
    ]
    if args.budget_s[preset] > 0:
        overrides.append(f"collector.max_train_seconds={args.budget_s[preset]}")
    overrides += args.override
    cfg = make_config(overrides)
    t0 = time.perf_counter()
    summary = main(cfg)
    wall = time.perf_counter() - t0
    evals = summary["evals"]
    t90, f90 = first_reaching(evals, "success_rate", lambda s: s >= 0.90)
    t95, f95 = first_reaching(evals, "success_rate", lambda s: s >= 0.95)
    t2cm, f2cm = first_reaching(evals, "final_distance_median", lambda d: d <= 0.02)
    last = evals[-1] if evals else {}
    return {
        "preset": preset, "seed": seed, "t90_s": t90, "steps90": f90, "t95_s": t95, "steps95": f95,
        "t2cm_s": t2cm, "steps2cm": f2cm, "train_s": summary["train_time_s"], "frames": summary["frames"],
        "wall_s": wall, "final": last, "evals": evals,
    }


def _fmt(v, pattern="{:.1f}"):
    return "—" if v is None else pattern.format(v)


def _median(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def _median_time(values):
    """Median of times-to-event over seeds, a seed that never got there counting as later than any other
    (so the median is "—" once half the seeds never got there)."""
    if not values:
        return None
    m = statistics.median([math.inf if v is None else v for v in values])
    return None if math.isinf(m) else m


def main_cli() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--presets", nargs="+", default=["fast", "paper"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    p.add_argument("--paper-seeds", nargs="+", type=int, default=[0], help="seeds for the paper preset")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--eval-episodes", type=int, default=2048)
    p.add_argument("--fast-eval-interval", type=int, default=4)
    p.add_argument("--paper-eval-interval", type=int, default=10)
    p.add_argument("--fast-budget-s", type=float, default=45.0, help="training seconds per fast run")
    p.add_argument("--paper-budget-s", type=float, default=0.0, help="0 = the preset's full 10 M steps")
    p.add_argument("--out", type=Path, default=Path("runs/time_to_success"))
    p.add_argument("--json", type=Path, default=None, help="also write all results here")
    p.add_argument("override", nargs="*", help="extra key=value overrides for every run")
    args = p.parse_args()
    args.eval_interval = {"fast": args.fast_eval_interval, "paper": args.paper_eval_interval,
                          "isaaclab": args.paper_eval_interval}
    args.budget_s = {"fast": args.fast_budget_s, "paper": args.paper_budget_s, "isaaclab": args.paper_budget_s}

    print(f"# time to success — {machine_line(args.threads)}, eval {args.eval_episodes} episodes every "
          f"{args.fast_eval_interval} (fast) / {args.paper_eval_interval} (paper) iterations")
    results = []
    for preset in args.presets:
        seeds = args.paper_seeds if preset != "fast" else args.seeds
        for seed in seeds:
            r = run_one(preset, seed, args)
            results.append(r)
            f = r["final"]
            print(f"{preset} seed {seed}: 90% at {_fmt(r['t90_s'])} s, 95% at {_fmt(r['t95_s'])} s, "
                  f"2 cm at {_fmt(r['t2cm_s'])} s; final success {_fmt(f.get('success_rate'), '{:.3f}')}, "
                  f"median dist {_fmt(f.get('final_distance_median'), '{:.4f}')} m", flush=True)

    header = ("| preset | seed | s to 90 % | steps to 90 % | s to 95 % | steps to 95 % | s to ≤2 cm | final success "
              "| final dist median (m) | p95 (m) | offset (m) | drift RMS (m) | overshoot (m) | time to reach (s) "
              "| train s | steps |")
    print()
    print(header)
    print("|" + "---|" * (header.count("|") - 1))
    for r in results:
        f = r["final"]
        print(f"| {r['preset']} | {r['seed']} | {_fmt(r['t90_s'])} | {_fmt(r['steps90'], '{:,}')} | "
              f"{_fmt(r['t95_s'])} | {_fmt(r['steps95'], '{:,}')} | {_fmt(r['t2cm_s'])} | "
              f"{_fmt(f.get('success_rate'), '{:.3f}')} | {_fmt(f.get('final_distance_median'), '{:.4f}')} | "
              f"{_fmt(f.get('final_distance_p95'), '{:.4f}')} | {_fmt(f.get('steady_state_offset'), '{:.4f}')} | "
              f"{_fmt(f.get('hover_drift_rms'), '{:.4f}')} | {_fmt(f.get('overshoot_mean'), '{:.4f}')} | "
              f"{_fmt(f.get('time_to_reach_mean'), '{:.2f}')} | {r['train_s']:.1f} | {r['frames']:,} |")
    print()
    medians = {}
    for preset in args.presets:
        rs = [r for r in results if r["preset"] == preset]
        med = {k: _median_time([r[k] for r in rs]) for k in ("t90_s", "t95_s", "t2cm_s", "steps95")}
        med["all_seeds_95"] = all(r["t95_s"] is not None for r in rs)
        med["final_dist_median"] = _median([r["final"].get("final_distance_median") for r in rs])
        med["final_drift_median"] = _median([r["final"].get("hover_drift_rms") for r in rs])
        med["final_success_min"] = min((r["final"].get("success_rate") or 0.0) for r in rs)
        medians[preset] = med
        print(f"median over {len(rs)} seed(s), {preset}: 90 % at {_fmt(med['t90_s'])} s, 95 % at "
              f"{_fmt(med['t95_s'])} s ({_fmt(med['steps95'], '{:,.0f}')} steps), ≤2 cm at {_fmt(med['t2cm_s'])} s, "
              f"final median distance {_fmt(med['final_dist_median'], '{:.4f}')} m, final hover drift "
              f"{_fmt(med['final_drift_median'], '{:.4f}')} m RMS; every seed reached 95 %: {med['all_seeds_95']}; "
              f"lowest final success {med['final_success_min']:.3f}")
    if "fast" in medians and "paper" in medians and medians["fast"]["t95_s"] and medians["paper"]["t95_s"]:
        print(f"ratio paper/fast, time to 95 %: {medians['paper']['t95_s'] / medians['fast']['t95_s']:.1f}×")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"results": results, "medians": medians}, indent=2, default=str))


if __name__ == "__main__":
    main_cli()
