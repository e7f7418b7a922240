"""Export a trained navigation policy: TorchScript, ONNX and dependency-free C for microcontrollers.

``python -m recipes.export --checkpoint RUN_OR_FILE --out DIR`` or, from Python,
``export_policy(deterministic_policy_module(actor), out_dir)``. See :mod:`recipes.export.export`.
"""

from . import export as _export
from .export import *  # noqa: F401,F403 - the package's API is the module's __all__

__all__ = list(_export.__all__)
