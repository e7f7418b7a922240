"""PPO on the point-to-point navigation task, from TorchRL parts.

Shaped like TorchRL's ``sota-implementations/ppo``: builders for env, models, loss and logger, then one
flat loop -- collect → GAE → epochs × minibatches of ``ClipPPOLoss`` → log → checkpoint -- with timed
sections. ``main(cfg)`` returns a summary dict; ``python -m recipes.ppo_navigation [key=value ...]`` runs it.

Every run writes one folder::

    <run_dir>/config.json          the full config
    <run_dir>/metrics.csv          one row per iteration (also sent to the TorchRL logger backend)
    <run_dir>/checkpoints/last.pt  atomic checkpoint, every ``checkpoint_interval`` iterations and at the end
    <run_dir>/eval/                final evaluation (metrics.json, table.md) and figures (*.png)

The training clock (``time/train_s``) excludes in-training evaluation and checkpoint writing.
"""

from __future__ import annotations

import copy
import csv
import json
import math
import os
import sys
import time
from pathlib import Path

import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from recipes.evaluate.rollout import base_env
from torchquad.envs import REWARD_TERM_NAMES, PointToPointEnv

from .checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from .config import TrainConfig, config_to_dict, make_config
from .models import deterministic_policy_module, make_actor_critic

__all__ = ["main", "make_env", "make_models", "make_loss", "make_logger", "cli"]


UPDATE_KEYS = ("observation", "action", "action_log_prob", "advantage", "value_target", "state_value", "loc", "scale")

# ---------------------------------------------------------------- builders
def make_sim2real_transforms(cfg: TrainConfig, seed: int) -> list:
    """Fresh latency / sensor-noise transforms of the ``sim2real`` section (empty when it is off)."""
    s = cfg.sim2real
    if not s.enabled:
        return []
    from torchquad.transforms import ActionDelay, ObservationDelay, ObservationNoise

    transforms = []
    if s.action_delay:
        transforms.append(ActionDelay(s.action_delay))
    if s.observation_delay:
        transforms.append(ObservationDelay(s.observation_delay))
    if s.noise_lin_vel or s.noise_ang_vel or s.noise_projected_gravity or s.noise_goal:
        transforms.append(ObservationNoise(lin_vel=s.noise_lin_vel, ang_vel=s.noise_ang_vel,
                                           projected_gravity=s.noise_projected_gravity, goal=s.noise_goal,
                                           seed=seed))
    return transforms


def make_env(cfg: TrainConfig):
    """The training env: :class:`PointToPointEnv`, wrapped in the ``sim2real`` transforms when enabled."""
    env = PointToPointEnv(cfg.env, seed=cfg.seed)
    transforms = make_sim2real_transforms(cfg, seed=cfg.seed + 1)
    if transforms:
        from torchrl.envs import Compose, TransformedEnv

        env = TransformedEnv(env, Compose(*transforms))
    return env


def make_models(cfg: TrainConfig, env):
    m = cfg.model
    actor, critic, encoder = make_actor_critic(
        actor_hidden=tuple(m.actor_hidden),
        critic_hidden=tuple(m.critic_hidden),
        activation=m.activation,
        init_std=m.init_std,
        normalize_observations=m.normalize_observations,
        goal_log_scale=m.goal_log_scale,
        action_spec=env.action_spec,
    )
    return actor.to(env.device), critic.to(env.device), encoder


def make_loss(cfg: TrainConfig, actor, critic):
    lc = cfg.loss
    advantage = GAE(gamma=lc.gamma, lmbda=lc.lmbda, value_network=critic, average_gae=False)
    loss = ClipPPOLoss(
        actor,
        critic,
        clip_epsilon=lc.clip_epsilon,
        entropy_bonus=lc.entropy_coeff > 0,
        entropy_coeff=lc.entropy_coeff if lc.entropy_coeff > 0 else None,
        critic_coeff=lc.critic_coeff,
        loss_critic_type=lc.loss_critic_type,
        normalize_advantage=lc.normalize_advantage,
        clip_value=lc.clip_epsilon if lc.clip_value else None,
    )
    return advantage, loss


def make_logger(cfg: TrainConfig, run_dir: Path):
    """A ``torchrl.record.loggers`` logger for the chosen backend, or ``None``."""
    if not cfg.logger.backend:
        return None
    from torchrl.record.loggers import get_logger

    kwargs = {}
    if cfg.logger.backend == "wandb":
        kwargs = dict(project=cfg.logger.project, config=config_to_dict(cfg))
    return get_logger(cfg.logger.backend, logger_name=str(run_dir), experiment_name="logs", **kwargs)


def _default_run_dir(cfg: TrainConfig) -> Path:
    return Path("runs") / f"{cfg.preset}-seed{cfg.seed}-{time.strftime('%Y%m%d-%H%M%S')}"


def _set_threads(cfg: TrainConfig) -> int:
    threads = cfg.threads or min(2, os.cpu_count() or 1)
    torch.set_num_threads(threads)
    return threads


def _desired_kl(cfg: TrainConfig, frames_done: int, total_frames: int, train_time: float) -> float:
    """The adaptive-KL target for the coming update (annealed when ``optim.desired_kl_final > 0``)."""
    o = cfg.optim
    if o.desired_kl_final <= 0:
        return o.desired_kl
    progress = frames_done / max(total_frames, 1)
    if cfg.collector.max_train_seconds > 0:
        progress = max(progress, train_time / cfg.collector.max_train_seconds)
    return o.desired_kl * (o.desired_kl_final / o.desired_kl) ** min(progress, 1.0)


class PolicyAverage:
    """Exponential moving average of an actor's parameters and float buffers, updated once per iteration:
    ``avg ← decay·avg + (1 − decay)·live``. The average is what gets evaluated and deployed; the live actor
    keeps collecting and learning."""

    def __init__(self, actor, decay: float):
        if not 0.0 < decay < 1.0:
            raise ValueError(f"model.ema_decay must be in (0, 1), got {decay!r}")
        self.decay = decay
        self.actor = copy.deepcopy(actor)
        for p in self.actor.parameters():
            p.requires_grad_(False)

    @torch.no_grad()
    def update(self, actor) -> None:
        for avg, live in zip(self.actor.parameters(), actor.parameters()):
            avg.lerp_(live, 1.0 - self.decay)
        for avg, live in zip(self.actor.buffers(), actor.buffers()):
            if avg.is_floating_point() and avg.dim() > 0:
                avg.lerp_(live, 1.0 - self.decay)
            else:
                avg.copy_(live)


# ---------------------------------------------------------------- statistics
def _gaussian_kl(loc0, scale0, loc1, scale1) -> torch.Tensor:
    """Mean KL(old || new) of diagonal Gaussians."""
    return (torch.log(scale1 / scale0) + (scale0**2 + (loc0 - loc1) ** 2) / (2.0 * scale1**2) - 0.5).sum(-1).mean()


@torch.no_grad()
def batch_statistics(data: TensorDict) -> dict[str, float]:
    """Per-iteration training statistics from a collected batch ``[N, T]``."""
    nxt = data["next"]
    stats = {"train/reward_per_step": nxt["reward"].mean()}
    done = nxt["done"].squeeze(-1)
    terminated = nxt["terminated"].squeeze(-1)
    truncated = nxt["truncated"].squeeze(-1)
    finished = done.sum()
    # rates over the episodes that ended in this batch: NaN (not 0) when none did, e.g. once every
    # episode runs to the time limit and they all end in some other iteration
    denom = torch.where(finished > 0, finished.to(torch.float32), torch.nan)
    stats["train/episodes_finished"] = finished.to(torch.float32)
    stats["train/crash_rate"] = terminated.sum() / denom
    stats["train/timeout_rate"] = truncated.sum() / denom
    if "info" in nxt.keys():
        info = nxt["info"]
        stats["train/distance"] = info["distance"].mean()
        reached = info["goal_reached"].squeeze(-1)
        # goal completion: episodes that ran to the time limit holding the goal condition at their end
        stats["train/success_rate"] = (reached & truncated).sum() / denom
        stats["train/final_distance"] = (info["distance"].squeeze(-1) * done).sum() / denom
        ep_terms = info["episode_reward_terms"][done]  # [episodes, terms]
        ep_len_s = (info["episode_length"][done].to(torch.float32)).clamp_min(1)
        if ep_terms.shape[0] > 0:
            stats["train/episode_return"] = ep_terms.sum(-1).mean()
            for k, name in enumerate(REWARD_TERM_NAMES):
                stats[f"episode_reward/{name}"] = ep_terms[:, k].mean()
            stats["train/episode_length"] = ep_len_s.mean()
    return {k: float(v) for k, v in stats.items()}


class MetricsCSV:
    """One row per iteration in ``metrics.csv``; new columns widen the header (the file is rewritten)."""

    def __init__(self, path: Path):
        self.path = path
        self.rows: list[dict] = []
        if path.exists():
            with open(path, newline="") as f:
                self.rows = [dict(r) for r in csv.DictReader(f)]

    def truncate_after(self, iteration: int) -> None:
        self.rows = [r for r in self.rows if int(float(r["iteration"])) <= iteration]

    def append(self, row: dict) -> None:
        self.rows.append(row)
        columns: list[str] = []
        for r in self.rows:
            columns += [c for c in r if c not in columns]
        tmp = self.path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=columns)
            writer.writeheader()
            writer.writerows(self.rows)
        os.replace(tmp, self.path)


# ---------------------------------------------------------------- main
def main(cfg: TrainConfig) -> dict:
    """Train (or resume), checkpoint, evaluate and plot. Returns a summary dict."""
    threads = _set_threads(cfg)
    torch.manual_seed(cfg.seed)
    run_dir = Path(cfg.run_dir) if cfg.run_dir else _default_run_dir(cfg)
    (run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
    ckpt_path = run_dir / "checkpoints" / "last.pt"

    env = make_env(cfg)
    actor, critic, encoder = make_models(cfg, env)
    advantage, loss_module = make_loss(cfg, actor, critic)
    ema = PolicyAverage(actor, cfg.model.ema_decay) if cfg.model.ema_decay > 0 else None
    optimizer = torch.optim.Adam(loss_module.parameters(), lr=cfg.optim.lr)
    lr = cfg.optim.lr

    frames_done, iteration, train_time = 0, 0, 0.0
    resumed = False
    if cfg.resume and ckpt_path.exists():
        state = load_checkpoint(ckpt_path)
        saved_model = state["config"]["model"]
        current_model = config_to_dict(cfg)["model"]
        if saved_model != current_model:
            raise CheckpointError(
                f"checkpoint {ckpt_path} was trained with model {saved_model}, but this run asks for "
                f"{current_model}; use another run_dir or resume=false")
        actor.load_state_dict(state["actor"])
        if ema is not None:
            ema.actor.load_state_dict(state.get("actor_ema") or state["actor"])
        critic.load_state_dict(state["critic"])
        optimizer.load_state_dict(state["optimizer"])
        lr = state["lr"]
        frames_done, iteration, train_time = state["frames"], state["iteration"], state["train_time_s"]
        torch.set_rng_state(state["rng"]["torch"])
        base_env(env)._generator.set_state(state["rng"]["env"])
        resumed = True
    (run_dir / "config.json").write_text(json.dumps(config_to_dict(cfg), indent=2, default=str))

    frames_per_batch = cfg.frames_per_batch
    total_frames = cfg.collector.total_frames
    if cfg.collector.max_iterations > 0:
        total_frames = min(total_frames, cfg.collector.max_iterations * frames_per_batch)
    remaining = max(0, total_frames - frames_done)
    num_iterations = math.ceil(remaining / frames_per_batch)
    metrics_csv = MetricsCSV(run_dir / "metrics.csv")
    metrics_csv.truncate_after(iteration)
    logger = make_logger(cfg, run_dir)

    progress = None
    if cfg.logger.progress_bar and num_iterations > 0:
        try:
            from tqdm.auto import tqdm

            progress = tqdm(total=total_frames, initial=frames_done, unit="step", unit_scale=True,
                            dynamic_ncols=True, file=sys.stderr)
        except ImportError:
            progress = None

    def checkpoint():
        save_checkpoint(ckpt_path, {
            "config": config_to_dict(cfg),
            "actor": actor.state_dict(),
            **({"actor_ema": ema.actor.state_dict()} if ema is not None else {}),
            "critic": critic.state_dict(),
            "optimizer": optimizer.state_dict(),
            "lr": lr,
            "frames": frames_done,
            "iteration": iteration,
            "train_time_s": train_time,
            "rng": {"torch": torch.get_rng_state(), "env": base_env(env)._generator.get_state()},
        })

    evals: list[dict] = []
    summary: dict = {"run_dir": str(run_dir), "threads": threads, "resumed": resumed}
    if num_iterations > 0:
        collector = Collector(
            env,
            actor,
            frames_per_batch=frames_per_batch,
            total_frames=num_iterations * frames_per_batch,
            device=env.device,
            auto_register_policy_transforms=False,
        )
        minibatch_size = frames_per_batch // cfg.optim.num_minibatches
        t_iter = time.perf_counter()
        for data in collector:
            t_collected = time.perf_counter()
            timings = {"time/collect_s": t_collected - t_iter}
            stats = batch_statistics(data)
            encoder.update(data["observation"])

            with torch.no_grad():
                advantage(data)
            t_adv = time.perf_counter()
            timings["time/gae_s"] = t_adv - t_collected
            # only what the loss and the KL need: indexing minibatches out of the full batch (info, next, ...)
            # would cost more than the forward pass of the small networks
            flat = data.select(*UPDATE_KEYS).reshape(-1)
            loss_sums = {"loss/objective": 0.0, "loss/critic": 0.0, "loss/entropy": 0.0}
            kl_sum, n_updates = 0.0, 0
            desired_kl = _desired_kl(cfg, frames_done, total_frames, train_time)
            for _epoch in range(cfg.optim.num_epochs):
                perm = torch.randperm(flat.shape[0], device=flat.device)
                for k in range(cfg.optim.num_minibatches):
                    batch = flat[perm[k * minibatch_size:(k + 1) * minibatch_size]]
                    losses = loss_module(batch)
                    total = losses["loss_objective"] + losses["loss_critic"]
                    if "loss_entropy" in losses.keys():
                        total = total + losses["loss_entropy"]
                    optimizer.zero_grad(set_to_none=True)
                    total.backward()
                    torch.nn.utils.clip_grad_norm_(loss_module.parameters(), cfg.optim.max_grad_norm)
                    optimizer.step()
                    with torch.no_grad():
                        loc, scale = actor.module[0].module(batch["observation"])
                        kl = _gaussian_kl(batch["loc"], batch["scale"], loc, scale)
                    if cfg.optim.schedule == "adaptive_kl":
                        # rsl_rl's rule; one host sync per minibatch, outside the env step path
                        kl_value = float(kl)
                        if kl_value > 2.0 * desired_kl:
                            lr = max(cfg.optim.lr_min, lr / 1.5)
                        elif 0.0 < kl_value < 0.5 * desired_kl:
                            lr = min(cfg.optim.lr_max, lr * 1.5)
                        for group in optimizer.param_groups:
                            group["lr"] = lr
                    kl_sum += float(kl)
                    n_updates += 1
                    loss_sums["loss/objective"] += float(losses["loss_objective"].detach())
                    loss_sums["loss/critic"] += float(losses["loss_critic"].detach())
                    if "loss_entropy" in losses.keys():
                        loss_sums["loss/entropy"] += float(losses["loss_entropy"].detach())
            if cfg.optim.schedule == "linear":
                lr = cfg.optim.lr * max(0.0, 1.0 - (frames_done + frames_per_batch) / total_frames)
                for group in optimizer.param_groups:
                    group["lr"] = lr
            collector.update_policy_weights_()
            if ema is not None:
                ema.update(actor)
            t_update = time.perf_counter()
            timings["time/update_s"] = t_update - t_adv
            iteration += 1
            frames_done += frames_per_batch
            iter_time = t_update - t_iter
            train_time += iter_time

            row = {"iteration": iteration, "frames": frames_done, "time/train_s": train_time,
                   "time/iteration_s": iter_time, "fps": frames_per_batch / iter_time,
                   "collect_fps": frames_per_batch / max(timings["time/collect_s"], 1e-9),
                   "lr": lr, "kl": kl_sum / max(n_updates, 1), "desired_kl": desired_kl,
                   "action_std": float(actor.module[0].module.log_std.detach().exp().mean()), **timings, **stats}
            row.update({k: v / max(n_updates, 1) for k, v in loss_sums.items()})

            stop = False
            if cfg.eval.interval > 0 and iteration % cfg.eval.interval == 0:
                result = _quick_eval(ema.actor if ema else actor, cfg, cfg.eval.episodes)
                result.update(iteration=iteration, frames=frames_done, train_time_s=train_time)
                evals.append(result)
                row["eval/success_rate"] = result["success_rate"]
                row["eval/final_distance_median"] = result["final_distance_median"]
                stop = cfg.eval.stop_at_success > 0 and result["success_rate"] >= cfg.eval.stop_at_success
            metrics_csv.append(row)
            if logger is not None:
                for key, value in row.items():
                    if key not in ("iteration", "frames"):
                        logger.log_scalar(key, value, step=frames_done)
            if progress is not None:
                progress.update(frames_per_batch)
                postfix = {"sps": f"{row['fps']:.0f}", "ret": f"{stats.get('train/episode_return', float('nan')):.1f}",
                           "succ": f"{stats.get('train/success_rate', float('nan')):.2f}"}
                if "eval/success_rate" in row:
                    postfix["eval"] = f"{row['eval/success_rate']:.2f}"
                progress.set_postfix(postfix)
            if cfg.checkpoint_interval > 0 and iteration % cfg.checkpoint_interval == 0:
                checkpoint()
            if cfg.collector.max_train_seconds > 0 and train_time >= cfg.collector.max_train_seconds:
                stop = True
            if stop:
                break
            t_iter = time.perf_counter()
        collector.shutdown()
        if progress is not None:
            progress.close()
        if cfg.eval.interval > 0 and (not evals or evals[-1]["iteration"] != iteration):
            # the run's last policy is always evaluated, whatever the interval
            result = _quick_eval(ema.actor if ema else actor, cfg, cfg.eval.episodes)
            result.update(iteration=iteration, frames=frames_done, train_time_s=train_time)
            evals.append(result)
    checkpoint()
    summary.update(frames=frames_done, iterations=iteration, train_time_s=train_time, evals=evals)
    if metrics_csv.rows:
        last = metrics_csv.rows[-1]
        summary["last"] = {k: float(v) for k, v in last.items() if v not in ("", None)}
    if cfg.eval.final:
        summary["final_eval"] = _final_eval(ema.actor if ema else actor, cfg, run_dir, metrics_csv.rows)
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    return summary


# ---------------------------------------------------------------- evaluation hooks
def _quick_eval(actor, cfg: TrainConfig, episodes: int) -> dict:
    """Held-goal success and precision of the deterministic policy on fresh episodes of the training task
    (seeded apart from training; run off the training clock). Flat dict of headline numbers."""
    from recipes.evaluate.metrics import summarize
    from recipes.evaluate.rollout import rollout_episodes

    policy = deterministic_policy_module(actor)
    was_training = policy.training
    m = summarize(rollout_episodes(cfg.env, policy, num_episodes=episodes, seed=10_000 + cfg.seed,
                                   transforms=make_sim2real_transforms(cfg, seed=20_000 + cfg.seed) or None))
    policy.train(was_training)
    return {
        "success_rate": m["success_rate"],
        "crash_rate": m["crash_rate"],
        "final_distance_median": m["final_distance_m"]["median"],
        "final_distance_p95": m["final_distance_m"]["p95"],
        "steady_state_offset": m["steady_state_offset_m"]["median"],
        "hover_drift_rms": m["hover_drift_m"]["median"],
        "overshoot_mean": m["overshoot_m"]["mean"],
        "time_to_reach_mean": m["time_to_reach_s"]["mean"],
    }


def _final_eval(actor, cfg: TrainConfig, run_dir: Path, rows: list[dict]) -> dict:
    from recipes.evaluate.evaluate import evaluate_run

    policy = deterministic_policy_module(actor)
    return evaluate_run(policy, cfg.env, run_dir, num_episodes=cfg.eval.final_episodes, seed=cfg.seed,
                        training_rows=rows)


def cli(argv: list[str] | None = None) -> dict:
    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__)
        print("usage: python -m recipes.ppo_navigation [preset=paper|isaaclab|fast] [section.key=value ...]")
        return {}
    cfg = make_config(argv)
    summary = main(cfg)
    print(json.dumps({k: v for k, v in summary.items() if k != "evals"}, indent=2, default=str))
    return summary
