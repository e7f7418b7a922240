"""Export a trained navigation policy: TorchScript, ONNX and dependency-free C for microcontrollers.

``python -m recipes.export --checkpoint RUN_OR_FILE --out DIR`` or, from Python,
``export_policy(deterministic_policy_module(actor), out_dir)``. See :mod:`recipes.export.export`.
"""

from .export import (
    ACTION_DIM,
    OBS_DIM,
    CPolicy,
    FoldedMLP,
    compile_c_library,
    export_c,
    export_onnx,
    export_policy,
    export_torchscript,
    fold_policy,
    sample_observations,
    verify_export,
)

__all__ = [
    "export_policy",
    "export_torchscript",
    "export_onnx",
    "export_c",
    "compile_c_library",
    "CPolicy",
    "FoldedMLP",
    "fold_policy",
    "sample_observations",
    "verify_export",
    "OBS_DIM",
    "ACTION_DIM",
]
