"""Export a deterministic navigation policy to TorchScript, ONNX and dependency-free C.

The input is the plain ``obs [N, 12] -> action [N, 4]`` module of
:func:`recipes.ppo_navigation.models.deterministic_policy_module` (observation normalisation + MLP +
clamp to [-1, 1]). Files written to ``out_dir`` (``name`` defaults to ``"policy"``):

* ``policy.pt``   TorchScript (``torch.jit.trace``), the module as is;
* ``policy.onnx`` ONNX (opset 17, input ``"observation"`` ``[batch, 12]``, output ``"action"`` ``[batch, 4]``,
  dynamic batch axis), written with the TorchScript-based exporter (``dynamo=False``), which needs no
  ``onnxscript`` and works offline;
* ``c/``          ``torchquad_policy.h`` (API), ``torchquad_policy.c`` (generic MLP evaluator),
  ``torchquad_policy_weights.h`` (``static const float`` weights, normalisation folded into the first
  layer), ``torchquad_policy_test_vectors.h`` + ``torchquad_policy_selftest.c`` (on-target check);
* ``metadata.json`` interface, architecture, files and the verification errors.

Folding: ``RunningNorm`` computes ``clamp((x - μ) / s, -c, c)`` with ``s = sqrt(var + eps)``. Since ``s > 0``
this equals ``(clamp(x, μ - c·s, μ + c·s) - μ) / s``, so the C code clamps the raw observation to per-input
bounds and the first layer becomes ``W' = W / s``, ``b' = b - W' μ`` (computed in float64, stored as
float32): exact up to float rounding, clip included. A policy trained with ``model.goal_log_scale > 0``
first maps the goal components ``obs[9:12]`` to ``sign(g)·ln(1 + |g|/scale)``; every format applies that
map before the clamp (the bounds are then in feature units).
"""

from __future__ import annotations

import copy
import ctypes
import json
import math
import shutil
import subprocess
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn

from recipes.ppo_navigation.models import GoalLogFeatures

__all__ = [
    "FoldedMLP",
    "fold_policy",
    "export_policy",
    "export_torchscript",
    "export_onnx",
    "export_c",
    "compile_c_library",
    "CPolicy",
    "sample_observations",
    "verify_export",
    "OBS_DIM",
    "ACTION_DIM",
]

OBS_DIM = 12
ACTION_DIM = 4
C_TEMPLATE_DIR = Path(__file__).parent / "c_template"
_ACTIVATIONS = {"none": 0, "relu": 1, "elu": 2, "tanh": 3}


# ----------------------------------------------------------------------------------------------- folding
@dataclass
class FoldedMLP:
    """A policy as ``clamp(x, lo, hi)`` → ``Linear`` → activation → … → clamp(±output_clip), in float64.

    ``layers`` holds ``(weight [out, in], bias [out], activation, elu_alpha)``; ``activation`` is one of
    ``"none"``, ``"relu"``, ``"elu"``, ``"tanh"``. ``input_lo``/``input_hi`` are ``None`` when the policy has
    no normalisation clip.
    """

    layers: list[tuple[torch.Tensor, torch.Tensor, str, float]]
    input_lo: torch.Tensor | None = None
    input_hi: torch.Tensor | None = None
    output_clip: float = 1.0
    normalization: dict[str, Any] = field(default_factory=dict)
    goal_log_scale: float = 0.0  # > 0: obs[9:12] -> sign(g) ln(1 + |g| / scale) before the clamp (m)

    @property
    def in_features(self) -> int:
        return self.layers[0][0].shape[1]

    @property
    def out_features(self) -> int:
        return self.layers[-1][0].shape[0]

    @property
    def widths(self) -> list[int]:
        return [self.in_features] + [w.shape[0] for w, _, _, _ in self.layers]

    def to_module(self) -> nn.Module:
        """The folded network as a float32 torch module (checks the folding against the original)."""
        return _FoldedModule(self)


class _FoldedModule(nn.Module):
    def __init__(self, folded: FoldedMLP):
        super().__init__()
        self.folded = folded
        self.features = GoalLogFeatures(folded.goal_log_scale)
        self.linears = nn.ModuleList()
        for w, b, _, _ in folded.layers:
            lin = nn.Linear(w.shape[1], w.shape[0])
            with torch.no_grad():
                lin.weight.copy_(w.float())
                lin.bias.copy_(b.float())
            self.linears.append(lin)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f = self.folded
        x = self.features(x)
        if f.input_lo is not None:
            x = torch.maximum(torch.minimum(x, f.input_hi.to(x)), f.input_lo.to(x))
        for lin, (_, _, act, alpha) in zip(self.linears, f.layers):
            x = lin(x)
            if act == "relu":
                x = torch.relu(x)
            elif act == "elu":
                x = nn.functional.elu(x, alpha)
            elif act == "tanh":
                x = torch.tanh(x)
        return x.clamp(-f.output_clip, f.output_clip)


def _mlp_layers(mlp: nn.Module) -> list[tuple[torch.Tensor, torch.Tensor, str, float]]:
    modules = list(mlp) if isinstance(mlp, nn.Sequential) else [mlp]
    layers: list[list] = []
    for m in modules:
        if isinstance(m, nn.Linear):
            bias = m.bias if m.bias is not None else torch.zeros(m.out_features)
            layers.append([m.weight.detach().double().cpu(), bias.detach().double().cpu(), "none", 1.0])
        elif isinstance(m, (nn.ReLU, nn.ELU, nn.Tanh)):
            if not layers or layers[-1][2] != "none":
                raise ValueError(f"C export: activation {type(m).__name__} must follow a Linear layer")
            layers[-1][2] = {nn.ReLU: "relu", nn.ELU: "elu", nn.Tanh: "tanh"}[type(m)]
            layers[-1][3] = float(getattr(m, "alpha", 1.0))
        elif isinstance(m, (nn.Identity, nn.Dropout)):
            continue
        else:
            raise ValueError(f"C export supports Linear/ReLU/ELU/Tanh MLPs, found {type(m).__name__}")
    if not layers:
        raise ValueError("C export: the policy has no Linear layer")
    for (w0, _, _, _), (w1, _, _, _) in zip(layers, layers[1:]):
        if w1.shape[1] != w0.shape[0]:
            raise ValueError(f"C export: layer widths do not chain ({w0.shape[0]} -> {w1.shape[1]})")
    return [tuple(layer) for layer in layers]


def fold_policy(policy: nn.Module, output_clip: float = 1.0) -> FoldedMLP:
    """Extract a :class:`FoldedMLP` from a deterministic policy module.

    Accepts the module of ``deterministic_policy_module`` (attributes ``norm``, a ``RunningNorm``, and
    ``mlp``, an ``nn.Sequential``) or a bare ``nn.Sequential`` MLP (no normalisation).
    """
    mlp = getattr(policy, "mlp", policy)
    layers = _mlp_layers(mlp)
    norm = getattr(policy, "norm", None)
    features = getattr(policy, "features", None)
    folded = FoldedMLP(layers=layers, output_clip=output_clip, goal_log_scale=float(getattr(features, "scale", 0.0)))
    if norm is not None and getattr(norm, "enabled", False):
        # the same float32 arithmetic as RunningNorm.forward for the scale, then fold in float64
        scale = torch.sqrt(norm.var.detach().float().cpu() + norm.eps).double()
        mean = norm.mean.detach().double().cpu()
        w, b, act, alpha = layers[0]
        w_folded = w / scale
        b_folded = b - w_folded @ mean
        folded.layers[0] = (w_folded, b_folded, act, alpha)
        clip = float(norm.clip)
        if math.isfinite(clip):
            folded.input_lo, folded.input_hi = mean - clip * scale, mean + clip * scale
        folded.normalization = {"mean": mean.tolist(), "std": scale.tolist(), "clip": clip,
                                "eps": float(norm.eps), "folded_into_first_layer": True}
    return folded


# ----------------------------------------------------------------------------------------------- torch formats
def _prepare(policy: nn.Module) -> nn.Module:
    module = copy.deepcopy(policy).to("cpu", torch.float32).eval()
    for p in module.parameters():
        p.requires_grad_(False)
    return module


def export_torchscript(policy: nn.Module, path: str | Path, batch: int = 8) -> Path:
    """Trace the policy to TorchScript at ``path`` (any batch size works when loaded)."""
    module = _prepare(policy)
    example = torch.randn(batch, OBS_DIM)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # torch.jit is deprecated in torch >= 2.10
        traced = torch.jit.trace(module, (example,), check_inputs=[(torch.randn(3, OBS_DIM),)])
        traced.save(str(path))
    return Path(path)


def export_onnx(policy: nn.Module, path: str | Path, opset: int = 17) -> Path:
    """Write ONNX with a dynamic batch axis (``"observation"`` → ``"action"``)."""
    module = _prepare(policy)
    example = torch.randn(8, OBS_DIM)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            module, (example,), str(path), dynamo=False, opset_version=opset,
            input_names=["observation"], output_names=["action"],
            dynamic_axes={"observation": {0: "batch"}, "action": {0: "batch"}},
        )
    try:
        import onnx

        onnx.checker.check_model(onnx.load(str(path)))
    except ImportError:
        pass
    return Path(path)


# ----------------------------------------------------------------------------------------------- C
def _c_float(v: float) -> str:
    """A C float literal that round-trips the float32 value (9 significant digits)."""
    if not math.isfinite(v):
        raise ValueError(f"C export: non-finite value {v!r}")
    text = f"{v:.9g}"
    return f"{text}f" if ("e" in text or "." in text) else f"{text}.0f"


def _c_floats(values: torch.Tensor, per_line: int = 8) -> str:
    items = [_c_float(v) for v in values.detach().to(torch.float32).flatten().tolist()]
    lines = [", ".join(items[i:i + per_line]) for i in range(0, len(items), per_line)]
    return "{\n    " + ",\n    ".join(lines) + "\n}"


def _weights_header(folded: FoldedMLP, source: str) -> str:
    n = len(folded.layers)
    weights = [w for w, _, _, _ in folded.layers]
    out = [
        "/* Generated by recipes.export: weights of a torchquad navigation policy. Do not edit.",
        f" * Source: {source}",
        f" * Architecture: {' -> '.join(map(str, folded.widths))}, activations "
        f"{[act for _, _, act, _ in folded.layers]}, output clamped to [-{folded.output_clip:g}, "
        f"{folded.output_clip:g}].",
        " * Observation normalisation is folded into layer 0 (W' = W / std, b' = b - W' mean); the",
        " * normaliser's clip is applied as a clamp of the raw observation to [input_lo, input_hi]. */",
        "#ifndef TORCHQUAD_POLICY_WEIGHTS_H",
        "#define TORCHQUAD_POLICY_WEIGHTS_H",
        "",
        f"#define TQ_NUM_LAYERS {n}",
        f"#define TQ_MAX_WIDTH {max(folded.widths)}",
        f"#define TQ_INPUT_CLAMP {0 if folded.input_lo is None else 1}",
        "/* > 0: obs[9..11] (goal, m) -> sign(g) * log1p(|g| * TQ_GOAL_LOG_INV_SCALE) before the clamp */",
        f"#define TQ_GOAL_LOG {1 if folded.goal_log_scale > 0 else 0}",
        f"#define TQ_GOAL_LOG_INV_SCALE "
        f"{_c_float(1.0 / folded.goal_log_scale if folded.goal_log_scale > 0 else 0.0)}",
        f"#define TQ_OUTPUT_CLIP {_c_float(folded.output_clip)}",
        "",
    ]
    if folded.input_lo is not None:
        out.append(f"static const float tq_input_lo[{folded.in_features}] = {_c_floats(folded.input_lo)};")
        out.append(f"static const float tq_input_hi[{folded.in_features}] = {_c_floats(folded.input_hi)};")
    for i, (w, b, _, _) in enumerate(folded.layers):
        out.append(f"/* layer {i}: {w.shape[1]} -> {w.shape[0]}, row-major weight[out][in] */")
        out.append(f"static const float tq_w{i}[{w.shape[0]} * {w.shape[1]}] = {_c_floats(w)};")
        out.append(f"static const float tq_b{i}[{w.shape[0]}] = {_c_floats(b)};")
    out += [
        "",
        f"static const float *const tq_weight[TQ_NUM_LAYERS] = {{{', '.join(f'tq_w{i}' for i in range(n))}}};",
        f"static const float *const tq_bias[TQ_NUM_LAYERS] = {{{', '.join(f'tq_b{i}' for i in range(n))}}};",
        f"static const int tq_in_features[TQ_NUM_LAYERS] = {{{', '.join(str(w.shape[1]) for w in weights)}}};",
        f"static const int tq_out_features[TQ_NUM_LAYERS] = {{{', '.join(str(w.shape[0]) for w in weights)}}};",
        "/* 0 = none, 1 = ReLU, 2 = ELU, 3 = Tanh */",
        f"static const int tq_activation[TQ_NUM_LAYERS] = "
        f"{{{', '.join(str(_ACTIVATIONS[a]) for _, _, a, _ in folded.layers)}}};",
        f"static const float tq_elu_alpha[TQ_NUM_LAYERS] = "
        f"{{{', '.join(_c_float(alpha) for *_, alpha in folded.layers)}}};",
        "",
        "#endif /* TORCHQUAD_POLICY_WEIGHTS_H */",
        "",
    ]
    return "\n".join(out)


def _test_vectors_header(policy: nn.Module, n: int = 8) -> str:
    obs = sample_observations(n, seed=123)
    with torch.no_grad():
        act = _prepare(policy)(obs)
    return "\n".join([
        "/* Generated by recipes.export: observations and the actions torch computes for them, for an",
        " * on-target check of the C policy (see torchquad_policy_selftest.c). */",
        "#ifndef TORCHQUAD_POLICY_TEST_VECTORS_H",
        "#define TORCHQUAD_POLICY_TEST_VECTORS_H",
        f"#define TQ_NUM_TEST_VECTORS {n}",
        f"static const float tq_test_obs[{n} * 12] = {_c_floats(obs)};",
        f"static const float tq_test_action[{n} * 4] = {_c_floats(act)};",
        "#endif",
        "",
    ])


def export_c(policy: nn.Module, out_dir: str | Path, source: str = "torchquad policy") -> Path:
    """Write the C export (see module docstring) into ``out_dir``; returns the directory."""
    folded = fold_policy(policy)
    if folded.in_features != OBS_DIM or folded.out_features != ACTION_DIM:
        raise ValueError(f"C export expects a {OBS_DIM} -> {ACTION_DIM} policy, got "
                         f"{folded.in_features} -> {folded.out_features}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for name in ("torchquad_policy.h", "torchquad_policy.c", "torchquad_policy_selftest.c"):
        shutil.copyfile(C_TEMPLATE_DIR / name, out_dir / name)
    (out_dir / "torchquad_policy_weights.h").write_text(_weights_header(folded, source))
    (out_dir / "torchquad_policy_test_vectors.h").write_text(_test_vectors_header(policy))
    return out_dir


def compile_c_library(c_dir: str | Path, cc: str | None = None, out: str | Path | None = None,
                      extra_flags: tuple[str, ...] = ()) -> Path:
    """Compile the C export into a shared library (for tests and host-side checks).

    Uses ``cc`` (or ``$CC``/``cc``/``gcc``/``clang``, the first found) with ``-std=c99 -O2 -Wall -Wextra
    -Werror``; raises ``FileNotFoundError`` without a compiler, ``RuntimeError`` with its output on errors.
    """
    import os

    c_dir = Path(c_dir)
    candidates = [cc] if cc else [os.environ.get("CC"), "cc", "gcc", "clang"]
    compiler = next((shutil.which(c) for c in candidates if c and shutil.which(c)), None)
    if compiler is None:
        raise FileNotFoundError("no C compiler found (tried $CC, cc, gcc, clang)")
    out = Path(out) if out else c_dir / "libtorchquad_policy.so"
    cmd = [compiler, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-shared", "-fPIC",
           *extra_flags, str(c_dir / "torchquad_policy.c"), str(c_dir / "torchquad_policy_selftest.c"),
           "-o", str(out), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"C compilation failed ({' '.join(cmd)}):\n{res.stdout}\n{res.stderr}")
    return out


class CPolicy:
    """Call a compiled C export from Python through ``ctypes``: ``CPolicy(lib)(obs [N, 12]) -> [N, 4]``."""

    def __init__(self, library: str | Path):
        self.lib = ctypes.CDLL(str(library))
        f = ctypes.POINTER(ctypes.c_float)
        self.lib.torchquad_policy.argtypes = [f, f]
        self.lib.torchquad_policy.restype = None
        self.lib.torchquad_policy_batch.argtypes = [f, f, ctypes.c_int]
        self.lib.torchquad_policy_batch.restype = None
        self.lib.torchquad_policy_selftest.argtypes = [ctypes.c_float]
        self.lib.torchquad_policy_selftest.restype = ctypes.c_int

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        obs = obs.detach().to("cpu", torch.float32).contiguous()
        n = obs.shape[0]
        out = torch.empty(n, ACTION_DIM, dtype=torch.float32)
        f = ctypes.POINTER(ctypes.c_float)
        self.lib.torchquad_policy_batch(ctypes.cast(obs.data_ptr(), f), ctypes.cast(out.data_ptr(), f), n)
        return out

    def single(self, obs: torch.Tensor) -> torch.Tensor:
        """One observation through ``torchquad_policy`` itself (the firmware entry point)."""
        x = (ctypes.c_float * OBS_DIM)(*obs.flatten().tolist())
        y = (ctypes.c_float * ACTION_DIM)()
        self.lib.torchquad_policy(x, y)
        return torch.tensor(list(y))

    def selftest(self, tol: float = 1e-5) -> int:
        """Number of embedded test vectors the C policy gets wrong by more than ``tol`` (0 = pass)."""
        return int(self.lib.torchquad_policy_selftest(tol))


# ----------------------------------------------------------------------------------------------- checks
def sample_observations(n: int, seed: int = 0, outliers: float = 0.05) -> torch.Tensor:
    """Plausible observations ``[n, 12]`` (body velocities, rates, unit gravity, goal offsets), with a
    fraction of large outliers that drive the normaliser into its clip."""
    g = torch.Generator().manual_seed(seed)
    lin = torch.randn(n, 3, generator=g) * 1.5
    ang = torch.randn(n, 3, generator=g) * 4.0
    grav = torch.randn(n, 3, generator=g)
    grav = grav / torch.linalg.vector_norm(grav, dim=-1, keepdim=True).clamp_min(1e-6)
    goal = (torch.rand(n, 3, generator=g) * 2 - 1) * 3.0
    obs = torch.cat((lin, ang, grav, goal), -1)
    mask = torch.rand(n, 12, generator=g) < outliers
    return torch.where(mask, torch.randn(n, 12, generator=g) * 100.0, obs)


def verify_export(policy: nn.Module, files: dict[str, Path], n: int = 4096, seed: int = 0,
                  c_library: Path | None = None) -> dict[str, float]:
    """Max absolute difference of each exported artifact vs the torch policy on ``n`` observations."""
    obs = sample_observations(n, seed)
    module = _prepare(policy)
    with torch.no_grad():
        ref = module(obs)
    errors: dict[str, float] = {}
    if "torchscript" in files:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            ts = torch.jit.load(str(files["torchscript"]))
        with torch.no_grad():
            errors["torchscript"] = (ts(obs) - ref).abs().max().item()
    if "onnx" in files:
        try:
            import onnxruntime as ort
        except ImportError:
            pass
        else:
            sess = ort.InferenceSession(str(files["onnx"]), providers=["CPUExecutionProvider"])
            out = torch.from_numpy(sess.run(["action"], {"observation": obs.numpy()})[0])
            errors["onnx"] = (out - ref).abs().max().item()
    # the C policy always clamps its output to [-1, 1], as the env does with any action: compare with that
    ref_clamped = ref.clamp(-1.0, 1.0)
    if c_library is not None:
        errors["c"] = (CPolicy(c_library)(obs) - ref_clamped).abs().max().item()
    try:
        folded = fold_policy(module).to_module()
    except ValueError:  # not a plain MLP: only the torch formats apply
        folded = None
    if folded is not None:
        with torch.no_grad():
            errors["folded"] = (folded(obs) - ref_clamped).abs().max().item()
    return errors


# ----------------------------------------------------------------------------------------------- entry point
def _interface() -> dict[str, Any]:
    return {
        "observation": {
            "shape": [OBS_DIM],
            "layout": ["lin_vel_b x,y,z (m/s)", "ang_vel_b x,y,z (rad/s)", "projected_gravity_b x,y,z",
                       "goal_b x,y,z (m)"],
            "frames": "body frame x forward, y left, z up; world z up; quaternions (w, x, y, z)",
        },
        "action": {
            "shape": [ACTION_DIM],
            "range": [-1.0, 1.0],
            "thrust_N": "1.9 * m * g * (a0 + 1) / 2 along body +z",
            "moments_Nm": "0.01 * a[1:4] (roll, pitch, yaw), body frame",
        },
        "control_rate_hz": 50,
        "physics_rate_hz": 100,
        "docs": "docs/policy_interface.md",
    }


def export_policy(
    policy: nn.Module,
    out_dir: str | Path,
    name: str = "policy",
    formats: tuple[str, ...] = ("torchscript", "onnx", "c"),
    config: dict | None = None,
    verify: bool = True,
    tolerance: float = 1e-5,
    source: str = "torchquad policy",
) -> dict[str, Path]:
    """Export ``policy`` (``obs [N, 12] -> action [N, 4]``) to ``out_dir`` in the given ``formats``.

    With ``verify`` the artifacts are re-run on 4096 observations (ONNX through ``onnxruntime`` if
    installed; C compiled with the system compiler if one is found) and a ``RuntimeError`` is raised if
    any differs from torch by more than ``tolerance · max(1, |action|max)`` (the C policy and the folded
    network against the torch output clamped to [-1, 1], as the env clamps actions). Returns
    ``{format: path}`` plus ``"metadata"``.
    """
    unknown = set(formats) - {"torchscript", "onnx", "c"}
    if unknown:
        raise ValueError(f"unknown export formats {sorted(unknown)}; choose from torchscript, onnx, c")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    module = _prepare(policy)
    with torch.no_grad():
        probe = module(torch.zeros(2, OBS_DIM))
    if probe.shape != (2, ACTION_DIM):
        raise ValueError(f"policy must map [N, {OBS_DIM}] to [N, {ACTION_DIM}], got {tuple(probe.shape)}")
    files: dict[str, Path] = {}
    if "torchscript" in formats:
        files["torchscript"] = export_torchscript(module, out_dir / f"{name}.pt")
    if "onnx" in formats:
        files["onnx"] = export_onnx(module, out_dir / f"{name}.onnx")
    library = None
    if "c" in formats:
        files["c"] = export_c(module, out_dir / "c", source=source)
        if verify:
            try:
                library = compile_c_library(files["c"], out=out_dir / "c" / "libtorchquad_policy.so")
            except FileNotFoundError:
                library = None
    errors: dict[str, float] = {}
    if verify:
        errors = verify_export(module, files, c_library=library)
        with torch.no_grad():
            scale = max(1.0, module(sample_observations(4096)).abs().max().item())
        bad = {k: v for k, v in errors.items() if not v <= tolerance * scale}
        if bad:
            raise RuntimeError(f"exported policy differs from torch by more than {tolerance * scale:g}: {bad}")
    try:
        folded = fold_policy(module)
        architecture = {"widths": folded.widths, "activations": [a for _, _, a, _ in folded.layers],
                        "goal_log_scale": folded.goal_log_scale}
        normalization = folded.normalization or None
    except ValueError:
        architecture = normalization = None
    meta = {
        "name": name,
        "source": source,
        "files": {k: str(v.relative_to(out_dir)) for k, v in files.items()},
        "architecture": architecture,
        "normalization": normalization,
        "interface": _interface(),
        "verification_max_abs_error": errors or None,
        "config": config,
    }
    files["metadata"] = out_dir / "metadata.json"
    files["metadata"].write_text(json.dumps(meta, indent=2, default=str))
    return files
