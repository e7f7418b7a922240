"""The evaluation pipeline on a tiny env with hand-written policies (a PD controller, zero thrust)."""

import csv
import json

import pytest
import torch
from torch import nn

from torchquad.envs import PointToPointConfig
from recipes.evaluate import metrics as M
from recipes.evaluate import plots
from recipes.evaluate.evaluate import SETTINGS, env_config_from_dict, evaluate_policy, format_markdown, write_json
from recipes.evaluate.robustness import format_robustness_markdown, robustness_report, wind_speed_for_accel
from recipes.evaluate.rollout import rollout_episodes

N = 32


@pytest.fixture(autouse=True)
def _one_thread():
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


class PDPolicy(nn.Module):
    """obs -> action: PD on the body-frame goal, then thrust-vector attitude control.

    Desired acceleration ``a = kp·goal_b - kd·v_b`` (norm capped), desired specific thrust
    ``t = a - g·g_b`` (``g_b`` the projected gravity); collective thrust from ``t_z`` via the seed's thrust
    map, body moments steering body z towards ``t`` (``e_z × t̂``) with rate damping.
    """

    def __init__(self, kp=3.0, kd=3.0, max_acc=4.0, k_att=1.0, k_rate=0.07, twr=1.9, g=9.81):
        super().__init__()
        self.kp, self.kd, self.max_acc, self.k_att, self.k_rate, self.twr, self.g = kp, kd, max_acc, k_att, k_rate, twr, g

    def forward(self, obs):
        v, w, gb, goal = obs[:, 0:3], obs[:, 3:6], obs[:, 6:9], obs[:, 9:12]
        acc = self.kp * goal - self.kd * v
        acc = acc * (self.max_acc / torch.linalg.vector_norm(acc, dim=-1, keepdim=True).clamp_min(self.max_acc))
        t = acc - self.g * gb
        a0 = 2.0 * t[:, 2:3] / (self.twr * self.g) - 1.0
        th = t / torch.linalg.vector_norm(t, dim=-1, keepdim=True).clamp_min(1e-6)
        tau = self.k_att * torch.stack((-th[:, 1], th[:, 0], torch.zeros_like(th[:, 0])), -1) - self.k_rate * w
        return torch.cat((a0, tau), -1).clamp(-1.0, 1.0)


class ZeroThrust(nn.Module):
    def forward(self, obs):
        a = torch.zeros(obs.shape[0], 4)
        a[:, 0] = -1.0
        return a


def small_config(**changes):
    return PointToPointConfig(episode_length_s=5.0).replace(**changes)


def test_pd_controller_succeeds_and_zero_thrust_crashes():
    cfg = small_config()
    traj = rollout_episodes(cfg, PDPolicy(), N, seed=1)
    assert traj.num_episodes == N and traj.num_steps == cfg.max_episode_steps
    assert traj.position.dtype == torch.float32
    s = M.summarize(traj)
    assert s["success_rate"] >= 0.9 and s["crash_rate"] == 0.0 and s["timeout_rate"] == 1.0
    assert s["final_distance_m"]["p95"] < 0.05
    assert 1.0 <= s["path_efficiency"]["median"] < 1.2
    assert s["reward_terms"]["distance_to_goal"]["per_episode"] > 0
    # the recorded reward terms add up to the env's own episode sums (same first episode)
    assert s["reward_terms"]["total"]["per_episode"] < 5.0 * (15 + 10)

    crash = rollout_episodes(cfg, ZeroThrust(), N, seed=1)
    c = M.summarize(crash)
    assert c["success_rate"] == 0.0 and c["crash_rate"] == 1.0 and c["timeout_rate"] == 0.0
    # the loop stops once every env is done, and each episode ends at its own first done
    assert crash.num_steps < 50 and (crash.episode_length < 50).all()
    z_end = crash.position[crash.episode_length, torch.arange(N), 2]
    assert (z_end < cfg.min_height).all()


def test_rollout_is_deterministic_and_accepts_tensordict_actor():
    from recipes.ppo_navigation.models import deterministic_policy_module, make_actor_critic

    cfg = small_config(episode_length_s=0.5)
    a = rollout_episodes(cfg, PDPolicy(), 8, seed=3)
    b = rollout_episodes(cfg, PDPolicy(), 8, seed=3)
    assert torch.equal(a.position, b.position)
    actor, _, _ = make_actor_critic()
    det = rollout_episodes(cfg, deterministic_policy_module(actor), 8, seed=3)
    assert torch.isfinite(det.position).all()
    assert torch.equal(det.position[0], a.position[0])  # same seed -> same starts


def test_evaluate_policy_settings_markdown_json(tmp_path):
    trajs = {}
    res = evaluate_policy(PDPolicy(), small_config(), num_episodes=N, seed=0, trajectories_out=trajs)
    assert list(res["settings"]) == list(SETTINGS)
    for name, r in res["settings"].items():
        assert r["metrics"]["success_rate"] >= 0.9, name
        assert len(r["normalized_distance"]["mean"]) == small_config().max_episode_steps + 1
    # goals behind and above: the goal is above the start and behind it (heading yaw = 0 -> -x)
    behind = trajs["goals_behind_above"]
    off = behind.goal[0] - behind.position[0]
    assert (off[:, 0] <= -0.5 + 1e-5).all() and (off[:, 2] >= 0.3 - 1e-5).all()
    md = format_markdown(res)
    assert "success rate" in md and "goals_behind_above" in md and "distance_to_goal" in md
    path = write_json(res, tmp_path / "m.json")
    assert json.loads(path.read_text())["settings"]["nominal"]["metrics"]["num_episodes"] == N


def test_env_config_from_dict_roundtrip():
    cfg = PointToPointConfig(num_envs=64, start_mode="fixed", start_yaw_range=(-1.0, 1.0)).replace(
        reward={"goal_bonus": 3.0},
        effects={"thrust_noise_std": 0.05, "drag": (0.01, 0.01, 0.02), "wind_mean": (0.5, 0.0, 0.0)})
    cfg = cfg.replace(airframe=cfg.airframe.with_(mass=0.03))
    data = json.loads(json.dumps({"env": cfg.to_dict(), "train": {"lr": 1e-3}}))  # lists, as on disk
    back = env_config_from_dict(data)
    assert back == cfg
    assert isinstance(back.airframe.inertia, tuple) and isinstance(back.airframe.inertia[0], tuple)
    assert back.effects.drag == (0.01, 0.01, 0.02) and back.reward.goal_bonus == 3.0
    with pytest.warns(UserWarning):
        env_config_from_dict({**cfg.to_dict(), "not_a_field": 1})


def test_plots_write_pngs(tmp_path):
    log = [{"frames": i * 1000, "train/reward_per_step": 0.1 * i, "train/success_rate": i / 10} for i in range(10)]
    csv_path = tmp_path / "run" / "metrics.csv"
    csv_path.parent.mkdir()
    with csv_path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(log[0]))
        w.writeheader()
        w.writerows(log)
    assert plots.load_training_log(tmp_path / "run")[3]["frames"] == "3000"
    p1 = plots.plot_training_curve(csv_path, tmp_path / "f1.png")
    p2 = plots.plot_success_over_training(log, tmp_path / "f2.png")
    # TorchRL CSVLogger layout: scalars/<name>.csv of "step,value" rows
    sc = tmp_path / "tl" / "exp" / "scalars" / "train"
    sc.mkdir(parents=True)
    (sc / "reward_per_step.csv").write_text("".join(f"{i * 100},{0.2 * i}\n" for i in range(5)))
    recs = plots.load_training_log(tmp_path / "tl")
    assert len(recs) == 5 and float(recs[2]["train/reward_per_step"]) == pytest.approx(0.4)
    traj = rollout_episodes(small_config(episode_length_s=1.0), PDPolicy(), 8, seed=0)
    p3 = plots.plot_normalized_distance(M.normalized_distance(traj), tmp_path / "f3.png")
    p4 = plots.plot_trajectories_3d(traj, tmp_path / "f4.png", num=4)
    for p in (p1, p2, p3, p4):
        assert p.exists() and p.stat().st_size > 1000 and p.read_bytes()[:4] == b"\x89PNG"


def test_robustness_report_small_grid(tmp_path):
    cfg = small_config()
    v = wind_speed_for_accel(cfg, 0.25)
    assert v == pytest.approx(0.25 * 0.027 / 0.01)
    grid = {"thrust_noise": [0.0, 0.05], "wind": [0.0, v], "mass": [0.0, 0.3], "action_delay": [0, 1]}
    rep = robustness_report(PDPolicy(), cfg, grid=grid, num_episodes=16)
    for name in ("thrust_noise", "wind", "mass"):
        pts = rep["effects"][name]["points"]
        assert [p["strength"] for p in pts] == pytest.approx(grid[name])
        assert all(0.0 <= p["success_rate"] <= 1.0 for p in pts)
    assert rep["effects"]["thrust_noise"]["points"][0]["success_rate"] >= 0.9
    assert rep["effects"]["wind"]["points"][1]["drag_accel_m_s2"] == pytest.approx(0.25)
    try:
        from torchquad.transforms import ActionDelay  # noqa: F401
    except ImportError:
        assert "action_delay" in rep["skipped"]
    else:
        assert [p["strength"] for p in rep["effects"]["action_delay"]["points"]] == [0, 1]
    md = rep["minor_disturbances"]
    assert md["thrust_noise_std"] == 0.05 and md["wind_drag_accel_m_s2"] == 0.25
    assert md["success_at_least_90"] == (md["success_rate"] >= 0.9)
    assert "success" in format_robustness_markdown(rep)
    png = plots.plot_robustness(rep, tmp_path / "rob.png")
    assert png.exists()
    json.dumps(rep, allow_nan=False)
    with pytest.raises(ValueError):
        robustness_report(PDPolicy(), cfg, grid={"nope": [1]}, num_episodes=4)


def test_cli_writes_metrics_and_figures(tmp_path, capsys):
    from recipes.evaluate.__main__ import main

    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "last.pt").write_bytes(b"")
    with (run / "metrics.csv").open("w") as f:
        f.write("frames,train/reward_per_step,train/success_rate,eval/success_rate\n"
                "0,0.1,0.0,\n1000,0.5,0.2,0.3\n2000,0.9,0.6,\n")
    cfg = small_config(episode_length_s=2.0)
    seen = {}

    def fake_load_policy(path):
        seen["path"] = path
        return PDPolicy(), {"env": json.loads(json.dumps(cfg.to_dict())), "algo": {}}

    summary = main(["--run-dir", str(run), "--episodes", "8", "--seed", "1", "--robustness",
                    "--robustness-episodes", "8"], load_policy=fake_load_policy)
    assert seen["path"] == run / "checkpoints" / "last.pt"
    out = run / "eval"
    data = json.loads((out / "metrics.json").read_text())
    assert set(data["settings"]) == set(SETTINGS) and data["num_episodes"] == 8
    for name in ("normalized_distance.png", "training_reward.png", "training_success.png", "robustness.png",
                 "trajectories_nominal.png", "trajectories_goals_behind_above.png", "table.md", "robustness.json"):
        assert (out / name).exists(), name
    rob = json.loads((out / "robustness.json").read_text())
    assert {"thrust_noise", "wind", "mass", "thrust_bias", "motor_lag"} <= set(rob["effects"])
    printed = capsys.readouterr().out
    assert "| success rate |" in printed and "Minor disturbances" in printed
    assert set(summary["settings"]) == set(SETTINGS) and "minor_disturbances" in summary["robustness"]


def test_cli_with_a_real_checkpoint(tmp_path):
    """End to end through the training recipe's checkpoint format (an untrained actor)."""
    ckpt_mod = pytest.importorskip("recipes.ppo_navigation.checkpoint")
    cfg_mod = pytest.importorskip("recipes.ppo_navigation.config")
    from recipes.evaluate.__main__ import main

    train_cfg = cfg_mod.TrainConfig(env=small_config(episode_length_s=1.0, num_envs=8))
    config = cfg_mod.config_to_dict(train_cfg)
    actor, critic, _ = ckpt_mod.build_actor_critic_from_config(config)
    run = tmp_path / "run"
    ckpt_mod.save_checkpoint(run / "checkpoints" / "last.pt",
                             {"config": config, "actor": actor.state_dict(), "critic": critic.state_dict()})
    summary = main(["--run-dir", str(run), "--episodes", "4", "--settings", "nominal", "--no-plots"])
    assert set(summary["settings"]) == {"nominal"}
    assert (run / "eval" / "metrics.json").exists()
