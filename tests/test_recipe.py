"""The PPO recipe end to end at tiny scale: config overrides, training, logging, checkpoints, resume."""

from __future__ import annotations

import csv
import math
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from recipes.ppo_navigation.checkpoint import CheckpointError, load_checkpoint, load_policy
from recipes.ppo_navigation.config import PRESETS, make_config
from recipes.ppo_navigation.train import main

REPO = Path(__file__).resolve().parents[1]

TINY = [
    "env.num_envs=16",
    "env.episode_length_s=1.0",
    "collector.steps_per_env=8",
    "model.actor_hidden=(16,16)",
    "model.critic_hidden=(16,16)",
    "optim.num_epochs=2",
    "optim.num_minibatches=2",
    "threads=1",
    "logger.progress_bar=false",
    "eval.final=false",
    "checkpoint_interval=1",
]


def _rows(run_dir: Path) -> list[dict]:
    with open(run_dir / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_presets_carry_the_documented_numbers():
    paper = make_config([])
    assert paper.env.num_envs == 4096 and paper.collector.total_frames == 10_000_000
    assert paper.model.actor_hidden == (128, 128) and paper.model.activation == "relu"
    assert paper.loss.entropy_coeff > 0
    isaac = make_config(["preset=isaaclab"])
    assert isaac.frames_per_batch == 98_304 and isaac.collector.total_frames == 200 * 98_304
    assert isaac.model.actor_hidden == (64, 64) and isaac.model.activation == "elu"
    assert isaac.loss.entropy_coeff == 0.0 and isaac.seed == 42
    assert isaac.optim.schedule == "adaptive_kl" and isaac.optim.desired_kl == 0.01
    assert isaac.env.start_mode == "fixed" and isaac.env.reward.goal_bonus == 0.0
    assert isaac.env.max_episode_steps == 499
    assert set(PRESETS) == {"paper", "isaaclab", "fast", "fast_dr"}
    dr = make_config(["preset=fast_dr"])
    assert dr.env.effects.randomizes_body and dr.env.effects.wind_enabled and dr.env.effects.thrust_noise_std > 0
    fast = make_config(["preset=fast"])
    assert fast.env.effects == type(dr.env.effects)()  # fast itself is clean
    # fast: the paper's task and interface with a precision term in the training reward, log goal features
    # and lambda 0.99 (README, Results); the paper preset keeps the paper's reward and encoding
    assert fast.env.reward.precision == 20.0 and fast.env.reward.precision_scale == 0.1
    assert fast.model.goal_log_scale == 0.02 and fast.loss.lmbda == 0.99 and fast.env.num_envs == 1024
    assert paper.env.reward.precision == 0.0 and paper.model.goal_log_scale == 0.0 and paper.loss.lmbda == 0.95
    assert dr.env.reward.precision == 0.0 and dr.model.goal_log_scale == 0.0 and dr.loss.lmbda == 0.95
    assert fast.model.goal_log_scale == 0.02  # building fast_dr did not change fast's shared sections


def test_sim2real_section_wraps_the_training_env_in_transforms():
    from torchrl.envs import TransformedEnv

    from recipes.ppo_navigation.train import make_env
    from torchquad.transforms import ActionDelay, ObservationNoise

    env = make_env(make_config(["preset=fast_dr", "env.num_envs=4"]))
    assert isinstance(env, TransformedEnv)
    kinds = [type(t) for t in env.transform]
    assert ActionDelay in kinds and ObservationNoise in kinds
    assert not isinstance(make_env(make_config(["preset=fast", "env.num_envs=4"])), TransformedEnv)


def test_overrides_are_typed_and_validated():
    cfg = make_config(["preset=fast", "env.num_envs=8", "optim.lr=0.001", "model.actor_hidden=(32,32)",
                       "env.reward.goal_bonus=0", "model.normalize_observations=true"])
    assert cfg.env.num_envs == 8 and cfg.optim.lr == 0.001 and cfg.model.actor_hidden == (32, 32)
    assert cfg.env.reward.goal_bonus == 0.0 and cfg.model.normalize_observations is True
    with pytest.raises(KeyError, match="nonsense"):
        make_config(["optim.nonsense=1"])
    with pytest.raises(ValueError, match="num_envs"):
        make_config(["env.num_envs=0"])
    with pytest.raises(ValueError, match="preset"):
        make_config(["preset=unknown"])
    with pytest.raises(ValueError, match="key=value"):
        make_config(["env.num_envs"])


def test_train_logs_checkpoints_and_resumes(tmp_path):
    run = tmp_path / "run"
    summary = main(make_config(TINY + ["collector.max_iterations=3", f"run_dir={run}"]))
    assert summary["iterations"] == 3 and summary["frames"] == 3 * 16 * 8 and not summary["resumed"]
    rows = _rows(run)
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3]
    for column in ("frames", "time/train_s", "fps", "lr", "kl", "loss/objective", "loss/critic",
                   "train/reward_per_step", "train/distance", "train/crash_rate", "train/timeout_rate",
                   "train/success_rate"):
        assert column in rows[0], column
        assert all(r[column] != "" for r in rows)
    # TorchRL's CSV logger wrote its own scalar files next to ours
    assert any((run / "logs").rglob("*.csv"))
    config = json.loads((run / "config.json").read_text())
    assert config["env"]["num_envs"] == 16
    state = load_checkpoint(run / "checkpoints" / "last.pt")
    assert state["iteration"] == 3 and state["frames"] == 3 * 128
    policy, saved_cfg = load_policy(run)
    action = policy(torch.zeros(5, 12))
    assert action.shape == (5, 4) and torch.isfinite(action).all() and action.abs().max() <= 1

    resumed = main(make_config(TINY + ["collector.max_iterations=5", f"run_dir={run}"]))
    assert resumed["resumed"] and resumed["iterations"] == 5 and resumed["frames"] == 5 * 128
    assert [int(r["iteration"]) for r in _rows(run)] == [1, 2, 3, 4, 5]
    assert resumed["train_time_s"] > summary["train_time_s"]


def test_resume_restores_identical_weights(tmp_path):
    run = tmp_path / "run"
    main(make_config(TINY + ["collector.max_iterations=2", f"run_dir={run}"]))
    before = load_checkpoint(run / "checkpoints" / "last.pt")["actor"]
    # zero further iterations: the run must load the checkpoint and save it back unchanged
    main(make_config(TINY + ["collector.max_iterations=2", f"run_dir={run}"]))
    after = load_checkpoint(run / "checkpoints" / "last.pt")["actor"]
    for key in before:
        assert torch.equal(before[key], after[key]), key


def test_bad_checkpoints_give_clear_errors(tmp_path):
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"this is not a checkpoint")
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(garbage)
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": 1}, foreign)
    with pytest.raises(CheckpointError, match="not a torchquad"):
        load_checkpoint(foreign)

    run = tmp_path / "run"
    main(make_config(TINY + ["collector.max_iterations=1", f"run_dir={run}"]))
    with pytest.raises(CheckpointError, match="model"):
        main(make_config(TINY + ["collector.max_iterations=2", "model.actor_hidden=(8,8)", f"run_dir={run}"]))
    # a truncated file (e.g. a copy interrupted half-way) is reported as corrupt
    ckpt = run / "checkpoints" / "last.pt"
    ckpt.write_bytes(ckpt.read_bytes()[:100])
    with pytest.raises(CheckpointError, match="corrupt"):
        main(make_config(TINY + ["collector.max_iterations=2", f"run_dir={run}"]))


def test_a_killed_run_resumes_from_its_last_checkpoint(tmp_path):
    run = tmp_path / "run"
    args = [sys.executable, "-m", "recipes.ppo_navigation", *TINY, "collector.max_iterations=100000",
            f"run_dir={run}"]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(args, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ckpt = run / "checkpoints" / "last.pt"
    def saved_iteration() -> int:
        try:
            return load_checkpoint(ckpt)["iteration"] if ckpt.exists() else 0
        except CheckpointError:
            return 0

    try:
        deadline = time.time() + 300  # generous: a loaded 2-core box imports torch slowly
        while time.time() < deadline and saved_iteration() < 2 and proc.poll() is None:
            time.sleep(0.2)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    saved = load_checkpoint(ckpt)["iteration"]
    assert saved >= 2
    summary = main(make_config(TINY + [f"collector.max_iterations={saved + 2}", f"run_dir={run}"]))
    assert summary["resumed"] and summary["iterations"] == saved + 2
    iterations = [int(r["iteration"]) for r in _rows(run)]
    assert iterations == list(range(1, saved + 3))


def test_final_evaluation_writes_report_and_figures(tmp_path):
    run = tmp_path / "run"
    summary = main(make_config(TINY[:-2] + ["eval.final=true", "eval.final_episodes=16", "checkpoint_interval=0",
                                            "collector.max_iterations=2", f"run_dir={run}"]))
    final = summary["final_eval"]
    assert set(final["settings"]) == {"nominal", "random_orientation", "goals_behind_above"}
    metrics = json.loads((run / "eval" / "metrics.json").read_text())
    nominal = metrics["settings"]["nominal"]["metrics"]
    assert nominal["num_episodes"] == 16
    assert 0.0 <= nominal["success_rate"] <= 1.0 and 0.0 <= nominal["crash_rate"] <= 1.0
    assert (run / "eval" / "table.md").read_text().count("|") > 10
    pngs = sorted(p.name for p in (run / "eval").glob("*.png"))
    assert "normalized_distance.png" in pngs and "training_reward.png" in pngs, pngs
    assert all((run / "eval" / p).stat().st_size > 1000 for p in pngs)
    assert json.loads((run / "summary.json").read_text())["iterations"] == 2


def test_short_training_beats_a_random_policy(tmp_path):
    """~20 s of PPO must clearly beat random actions on held-out episodes (return and crash rate)."""
    from recipes.evaluate.metrics import summarize
    from recipes.evaluate.rollout import rollout_episodes

    cfg = make_config(["preset=fast", "env.num_envs=512", "collector.max_iterations=30", "threads=1",
                       "logger.progress_bar=false", "logger.backend=", "eval.final=false",
                       "checkpoint_interval=0", f"run_dir={tmp_path / 'run'}"])
    main(cfg)
    policy, _ = load_policy(tmp_path / "run")
    generator = torch.Generator().manual_seed(0)

    def random_policy(obs):
        return torch.rand(obs.shape[0], 4, generator=generator) * 2 - 1

    trained = summarize(rollout_episodes(cfg.env, policy, num_episodes=256, seed=123))
    rand = summarize(rollout_episodes(cfg.env, random_policy, num_episodes=256, seed=123))
    trained_return = trained["reward_terms"]["total"]["per_episode"]
    rand_return = rand["reward_terms"]["total"]["per_episode"]
    assert rand["crash_rate"] > 0.9
    assert trained["crash_rate"] < rand["crash_rate"] - 0.5
    assert trained_return > rand_return + 20.0, (trained_return, rand_return)


def test_batch_statistics_rates_are_nan_when_no_episode_ended():
    from recipes.ppo_navigation.train import batch_statistics
    from torchquad.envs import REWARD_TERM_NAMES

    def batch(done_at_last: bool, terminated: bool = False):
        n, t, k = 4, 3, len(REWARD_TERM_NAMES)
        flags = torch.zeros(n, t, 1, dtype=torch.bool)
        term, trunc = flags.clone(), flags.clone()
        if done_at_last:
            (term if terminated else trunc)[:, -1] = True
        reached = torch.ones(n, t, 1, dtype=torch.bool)
        info = TensorDict({"distance": torch.full((n, t, 1), 0.05), "goal_reached": reached,
                           "episode_reward_terms": torch.ones(n, t, k),
                           "episode_length": torch.full((n, t, 1), 500)}, batch_size=[n, t])
        nxt = TensorDict({"reward": torch.ones(n, t, 1), "done": term | trunc, "terminated": term,
                          "truncated": trunc, "info": info}, batch_size=[n, t])
        return TensorDict({"next": nxt}, batch_size=[n, t])

    none_ended = batch_statistics(batch(False))
    assert none_ended["train/episodes_finished"] == 0
    for key in ("train/success_rate", "train/crash_rate", "train/timeout_rate", "train/final_distance"):
        assert math.isnan(none_ended[key]), key  # not 0: no episode ended, nothing to rate
    held = batch_statistics(batch(True))
    assert held["train/success_rate"] == 1.0 and held["train/timeout_rate"] == 1.0 and held["train/crash_rate"] == 0.0
    assert held["train/final_distance"] == pytest.approx(0.05)
    crashed = batch_statistics(batch(True, terminated=True))
    assert crashed["train/success_rate"] == 0.0 and crashed["train/crash_rate"] == 1.0
