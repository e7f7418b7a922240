"""``python -m recipes.evaluate --run-dir RUN [--episodes 4096] [--seed 0] [--robustness]``.

Loads the policy of a training run with ``recipes.ppo_navigation.checkpoint.load_policy`` (the run's
``checkpoints/last.pt`` unless ``--checkpoint`` names a file), evaluates it on the nominal task and the
generalisation settings, prints markdown tables and writes ``RUN/eval/metrics.json``, ``RUN/eval/table.md``
and the figures (training curves from ``RUN/metrics.csv`` when present, normalised distance to the goal,
sample 3-D trajectories); ``--robustness`` adds ``RUN/eval/robustness.{json,md,png}``.
See :func:`recipes.evaluate.evaluate.evaluate_run`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from .evaluate import SETTINGS, env_config_from_dict, evaluate_run

CHECKPOINT_NAMES = ("checkpoints/last.pt", "checkpoints/final.pt", "checkpoints/latest.pt", "policy.pt",
                    "checkpoint.pt", "final.pt")


def find_checkpoint(run_dir: Path) -> Path:
    """The run's checkpoint: the first of :data:`CHECKPOINT_NAMES` that exists, else the newest ``*.pt``
    under the run (outside ``eval/``), else the run directory itself (``load_policy`` accepts it)."""
    for name in CHECKPOINT_NAMES:
        if (run_dir / name).is_file():
            return run_dir / name
    found = [p for p in run_dir.rglob("*.pt") if "eval" not in p.relative_to(run_dir).parts]
    if found:
        return max(found, key=lambda p: p.stat().st_mtime)
    return run_dir


def _default_loader():
    try:
        from recipes.ppo_navigation.checkpoint import load_policy
    except ImportError as exc:  # the training recipe provides it
        raise SystemExit(f"cannot import recipes.ppo_navigation.checkpoint.load_policy: {exc}") from exc
    return load_policy


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m recipes.evaluate",
                                description="Evaluate a trained navigation policy and plot the paper's figures.")
    p.add_argument("--run-dir", required=True, type=Path, help="training run directory")
    p.add_argument("--checkpoint", type=Path, default=None, help="checkpoint file (default: found in the run)")
    p.add_argument("--episodes", type=int, default=4096, help="episodes per setting (default 4096)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS))
    p.add_argument("--device", default=None, help="override the env/policy device (e.g. cpu, cuda)")
    p.add_argument("--threads", type=int, default=1, help="torch.set_num_threads (default 1)")
    p.add_argument("--robustness", action="store_true", help="also run the robustness sweeps")
    p.add_argument("--robustness-episodes", type=int, default=1024, help="episodes per sweep point (default 1024)")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--num-trajectories", type=int, default=16, help="episodes drawn in the 3-D plots")
    return p


def main(argv=None, load_policy=None) -> dict:
    """CLI entry point; ``load_policy`` replaces the checkpoint loader (tests)."""
    args = build_parser().parse_args(argv)
    if args.threads and args.threads > 0:
        torch.set_num_threads(args.threads)
    ckpt = args.checkpoint or find_checkpoint(args.run_dir)
    policy, config = (load_policy or _default_loader())(ckpt)
    env_cfg = env_config_from_dict(config)
    if args.device:
        env_cfg = env_cfg.replace(device=args.device)
        if isinstance(policy, torch.nn.Module):
            policy = policy.to(args.device)
    return evaluate_run(policy, env_cfg, args.run_dir, num_episodes=args.episodes, seed=args.seed,
                        settings=tuple(args.settings), robustness=args.robustness,
                        robustness_episodes=args.robustness_episodes, plots=not args.no_plots,
                        num_trajectories=args.num_trajectories, checkpoint=ckpt)


if __name__ == "__main__":
    main()
