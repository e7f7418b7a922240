"""Evaluation of navigation policies: deterministic rollouts, precisely defined metrics, the paper's
figures and robustness sweeps. ``python -m recipes.evaluate --run-dir RUN`` runs it on a training run."""

from .evaluate import SETTINGS, env_config_from_dict, evaluate_policy, format_markdown, write_json
from .metrics import Trajectories, summarize
from .robustness import format_robustness_markdown, robustness_report
from .rollout import rollout_episodes

__all__ = [
    "Trajectories",
    "rollout_episodes",
    "summarize",
    "evaluate_policy",
    "env_config_from_dict",
    "format_markdown",
    "write_json",
    "SETTINGS",
    "robustness_report",
    "format_robustness_markdown",
]
