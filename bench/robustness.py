"""Robustness of a clean policy vs a domain-randomised one, on the same disturbance grid.

Trains the ``fast`` preset (clean task) and the ``fast_dr`` preset (domain randomisation + disturbances)
unless run directories are given, then sweeps each effect one at a time on the *clean* seed task
(``recipes.evaluate.robustness``: thrust noise, wind, action and observation latency, mass, thrust sag,
motor lag) and prints, per effect, the largest strength at which each policy keeps ≥ 90 % held-goal
success, plus the paper's "minor disturbances" point.

    python bench/robustness.py                                  # trains both (~2 × 60 s), then sweeps
    python bench/robustness.py --clean-run runs/a --dr-run runs/b --episodes 2048
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from _machine import machine_line  # noqa: E402

from recipes.evaluate.plots import plot_robustness  # noqa: E402
from recipes.evaluate.robustness import format_robustness_markdown, robustness_report  # noqa: E402
from recipes.ppo_navigation.checkpoint import load_policy  # noqa: E402
from recipes.ppo_navigation.config import make_config  # noqa: E402
from recipes.ppo_navigation.train import main as train  # noqa: E402
from torchquad.envs import PointToPointConfig  # noqa: E402


def ensure_run(preset: str, run_dir: Path | None, out: Path, args) -> Path:
    if run_dir is not None:
        return run_dir
    run_dir = out / preset
    train(make_config([f"preset={preset}", f"seed={args.seed}", f"threads={args.threads}",
                       f"collector.max_train_seconds={args.budget_s}", "eval.final=false",
                       "logger.progress_bar=false", f"run_dir={run_dir}", "resume=false"]))
    return run_dir


def kept_range(report: dict, threshold: float = 0.9) -> dict[str, float | None]:
    """Per effect, the largest |strength| such that every point up to it keeps success ≥ threshold."""
    kept = {}
    for name, effect in report["effects"].items():
        best = None
        for p in sorted(effect["points"], key=lambda p: abs(p["strength"])):
            if p["success_rate"] < threshold:
                break
            best = abs(p["strength"])
        kept[name] = best
    return kept


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--clean-run", type=Path, default=None)
    p.add_argument("--dr-run", type=Path, default=None)
    p.add_argument("--budget-s", type=float, default=60.0, help="training seconds per preset when training")
    p.add_argument("--episodes", type=int, default=1024)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", type=Path, default=Path("runs/robustness"))
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"# robustness — {machine_line(args.threads)}, {args.episodes} episodes per point")

    runs = {"clean": ensure_run("fast", args.clean_run, args.out, args),
            "domain_randomised": ensure_run("fast_dr", args.dr_run, args.out, args)}
    base = PointToPointConfig()  # the clean seed task: every sweep adds one effect to it
    reports = {}
    for label, run_dir in runs.items():
        torch.set_num_threads(args.threads)
        policy, _ = load_policy(run_dir)
        reports[label] = robustness_report(policy, base, num_episodes=args.episodes, seed=args.seed)
        plot_robustness(reports[label], args.out / f"robustness_{label}.png")
        print(f"\n## {label} policy ({run_dir})\n")
        print(format_robustness_markdown(reports[label]))

    kept = {label: kept_range(r) for label, r in reports.items()}
    print("\n## largest strength with ≥ 90 % success at every point up to it\n")
    print("| effect | unit | clean | domain-randomised |")
    print("|---|---|---|---|")
    for name, effect in reports["clean"]["effects"].items():
        c, d = kept["clean"].get(name), kept["domain_randomised"].get(name)
        print(f"| {name} | {effect['unit']} | {'—' if c is None else f'{c:g}'} | {'—' if d is None else f'{d:g}'} |")
    for label, r in reports.items():
        md = r.get("minor_disturbances")
        if md:
            print(f"\nminor disturbances ({md['definition']}): {label} success {100 * md['success_rate']:.1f} % "
                  f"(≥ 90 %: {md['success_at_least_90']})")
    (args.out / "robustness.json").write_text(json.dumps({"runs": {k: str(v) for k, v in runs.items()},
                                                          "reports": reports, "kept": kept}, indent=2, default=str))


if __name__ == "__main__":
    main()
