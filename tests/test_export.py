"""Policy export: TorchScript, ONNX (onnxruntime) and C (system compiler) against the torch policy."""

from __future__ import annotations

import copy
import json
import shutil
import warnings

import pytest
import torch
from torch import nn

from recipes.export import (
    CPolicy,
    compile_c_library,
    export_c,
    export_policy,
    fold_policy,
    sample_observations,
)
from recipes.ppo_navigation.models import deterministic_policy_module, make_actor_critic

HAS_CC = any(shutil.which(c) for c in ("cc", "gcc", "clang"))
N_OBS = 4096


def make_policy(hidden=(64, 64), activation="relu", normalize=True, seed=0, goal_log_scale=0.0) -> nn.Module:
    """A random actor with non-trivial normalisation statistics and O(1) outputs."""
    torch.manual_seed(seed)
    actor, _, encoder = make_actor_critic(actor_hidden=hidden, activation=activation,
                                          normalize_observations=normalize, goal_log_scale=goal_log_scale)
    norm = encoder.norm
    g = torch.Generator().manual_seed(seed + 1)
    with torch.no_grad():
        norm.mean.copy_(torch.randn(12, generator=g) * 0.5)
        norm.var.copy_(torch.rand(12, generator=g) * 3.0 + 0.05)
        norm.count.fill_(1e4)
        # undo make_actor_critic's small last layer so actions span [-1, 1] and rarely saturate
        actor.module[0].module.mlp[-1].weight.mul_(60.0)
    return deterministic_policy_module(actor).eval()


def reference(policy: nn.Module, obs: torch.Tensor) -> torch.Tensor:
    with torch.no_grad():
        return policy(obs)


def tolerance(ref: torch.Tensor) -> float:
    return 1e-5 * max(1.0, ref.abs().max().item())  # float32 tolerance relative to the output scale


@pytest.fixture(scope="module")
def obs() -> torch.Tensor:
    return sample_observations(N_OBS, seed=42)


def test_test_data_exercises_the_policy(obs):
    policy = make_policy()
    ref = reference(policy, obs)
    inside = (ref.abs() < 0.99).float().mean().item()
    assert 0.3 < inside < 1.0, inside  # outputs mostly unsaturated, some clamped
    normed = policy.norm(obs)
    assert (normed.abs() == policy.norm.clip).any()  # outliers reach the normaliser's clip


@pytest.mark.parametrize(
    "hidden,activation,normalize,goal_log_scale",
    [((128, 128), "relu", True, 0.0), ((32, 48, 16), "elu", True, 0.0), ((40,), "tanh", True, 0.0),
     ((64, 64), "elu", False, 0.0), ((64, 64), "relu", True, 0.05), ((32,), "tanh", False, 0.2)],
    ids=["relu-2x128", "elu-3-layers", "tanh-1-layer", "elu-no-norm", "relu-goal-log", "tanh-goal-log-no-norm"],
)
def test_exports_match_torch(tmp_path, obs, hidden, activation, normalize, goal_log_scale):
    policy = make_policy(hidden, activation, normalize, goal_log_scale=goal_log_scale)
    if goal_log_scale:  # the features must matter, or this case would not test their export
        plain = copy.deepcopy(policy)
        plain.features.scale = 0.0
        assert (reference(plain, obs) - reference(policy, obs)).abs().max() > 0.1
    ref = reference(policy, obs)
    tol = tolerance(ref)
    files = export_policy(policy, tmp_path, verify=False)
    assert {"torchscript", "onnx", "c", "metadata"} <= set(files)

    # TorchScript
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        ts = torch.jit.load(str(files["torchscript"]))
    with torch.no_grad():
        assert (ts(obs) - ref).abs().max().item() <= tol
        assert ts(obs[:1]).shape == (1, 4)

    # ONNX through onnxruntime, several batch sizes (dynamic batch axis)
    ort = pytest.importorskip("onnxruntime")
    sess = ort.InferenceSession(str(files["onnx"]), providers=["CPUExecutionProvider"])
    assert sess.get_inputs()[0].name == "observation" and sess.get_outputs()[0].name == "action"
    for batch in (1, 7, N_OBS):
        out = torch.from_numpy(sess.run(["action"], {"observation": obs[:batch].numpy()})[0])
        assert out.shape == (batch, 4)
        assert (out - ref[:batch]).abs().max().item() <= tol, batch

    # folded normalisation (the C export's network, in torch)
    folded = fold_policy(policy)
    assert (folded.input_lo is not None) == normalize
    assert folded.goal_log_scale == goal_log_scale
    assert (reference(folded.to_module(), obs) - ref).abs().max().item() <= tol

    # C, compiled with the system compiler, called through ctypes
    if not HAS_CC:
        pytest.skip("no C compiler")
    weights = (files["c"] / "torchquad_policy_weights.h").read_text()
    assert "static const float tq_w0" in weights
    lib = CPolicy(compile_c_library(files["c"]))
    out = lib(obs)
    assert (out - ref).abs().max().item() <= tol
    assert out.abs().max() <= 1.0
    for k in (0, 1, 2):  # the firmware entry point itself
        assert (lib.single(obs[k]) - ref[k]).abs().max().item() <= tol
    assert lib.selftest(1e-5) == 0


def test_folding_keeps_the_normaliser_clip_exactly():
    policy = make_policy()
    folded = fold_policy(policy)
    norm = policy.norm
    std = torch.sqrt(norm.var + norm.eps).double()
    torch.testing.assert_close(folded.input_lo, norm.mean.double() - norm.clip * std)
    torch.testing.assert_close(folded.input_hi, norm.mean.double() + norm.clip * std)
    # first layer: W' = W / std, b' = b - W' mean
    w, b = policy.mlp[0].weight.double(), policy.mlp[0].bias.double()
    torch.testing.assert_close(folded.layers[0][0], w / std)
    torch.testing.assert_close(folded.layers[0][1], b - (w / std) @ norm.mean.double())
    assert [a for _, _, a, _ in folded.layers] == ["relu", "relu", "none"]


def test_export_policy_verifies_and_writes_metadata(tmp_path):
    policy = make_policy((32, 32), "tanh")
    files = export_policy(policy, tmp_path, formats=("torchscript", "onnx", "c"), config={"run": "x"},
                          verify=True)
    meta = json.loads(files["metadata"].read_text())
    errors = meta["verification_max_abs_error"]
    assert {"torchscript", "onnx", "folded"} <= set(errors) and all(v <= 1e-5 for v in errors.values())
    if HAS_CC:
        assert "c" in errors
    assert meta["architecture"] == {"widths": [12, 32, 32, 4], "activations": ["tanh", "tanh", "none"],
                                    "goal_log_scale": 0.0}
    assert meta["normalization"]["folded_into_first_layer"] is True
    assert meta["config"] == {"run": "x"}
    assert meta["interface"]["control_rate_hz"] == 50


def test_c_export_rejects_what_it_cannot_represent(tmp_path):
    with pytest.raises(ValueError, match="Sigmoid"):
        export_c(nn.Sequential(nn.Linear(12, 8), nn.Sigmoid(), nn.Linear(8, 4)), tmp_path)
    with pytest.raises(ValueError, match="12 -> 4"):
        export_c(nn.Sequential(nn.Linear(10, 8), nn.ReLU(), nn.Linear(8, 4)), tmp_path)
    with pytest.raises(ValueError, match="formats"):
        export_policy(make_policy(), tmp_path, formats=("tflite",))
    # a bare Sequential MLP (no normaliser) is fine; torch formats work for any module
    files = export_policy(nn.Sequential(nn.Linear(12, 16), nn.ELU(0.5), nn.Linear(16, 4)), tmp_path / "seq",
                          verify=HAS_CC)
    assert files["c"].is_dir()


def test_cli_exports_a_checkpoint(tmp_path, capsys):
    checkpoint = pytest.importorskip("recipes.ppo_navigation.checkpoint")
    from recipes.export.__main__ import main

    model = {"actor_hidden": [32, 32], "critic_hidden": [32, 32], "activation": "elu", "init_std": 1.0,
             "normalize_observations": True}
    # a model section written before goal_log_scale existed still loads (as scale 0)
    actor, critic, encoder = checkpoint.build_actor_critic_from_config({"model": model})
    norm = encoder.norm
    with torch.no_grad():
        norm.mean.uniform_(-1, 1)
        norm.var.uniform_(0.2, 2.0)
    path = checkpoint.save_checkpoint(tmp_path / "ckpt.pt", {"config": {"model": model}, "actor": actor.state_dict(),
                                                               "critic": critic.state_dict()})
    out = tmp_path / "export"
    assert main(["--checkpoint", str(path), "--out", str(out), "--formats", "onnx", "c"] +
                ([] if HAS_CC else ["--no-verify"])) == 0
    assert (out / "policy.onnx").is_file() and (out / "c" / "torchquad_policy_weights.h").is_file()
    assert not (out / "policy.pt").exists()
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["config"]["model"] == model
    assert "verified against torch" in capsys.readouterr().out or not HAS_CC
    with pytest.raises(SystemExit):
        main(["--help"])
