"""``python -m recipes.export --checkpoint PATH --out DIR [--formats torchscript onnx c] [--no-verify]``

Loads the deterministic policy of a PPO checkpoint (a ``.pt`` file or a run directory, through
``recipes.ppo_navigation.checkpoint.load_policy``) and writes the exports plus ``metadata.json`` to DIR.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .export import export_policy


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m recipes.export", description=__doc__.split("\n\n")[1])
    parser.add_argument("--checkpoint", required=True, help="checkpoint file or run directory")
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--name", default="policy", help="base name of the TorchScript/ONNX files")
    parser.add_argument("--formats", nargs="+", default=["torchscript", "onnx", "c"],
                        choices=["torchscript", "onnx", "c"])
    parser.add_argument("--no-verify", action="store_true",
                        help="skip re-running the exports against torch (and compiling the C code)")
    parser.add_argument("--tolerance", type=float, default=1e-5, help="max abs error allowed in verification")
    args = parser.parse_args(argv)

    from recipes.ppo_navigation.checkpoint import load_policy

    policy, config = load_policy(args.checkpoint)
    files = export_policy(policy, args.out, name=args.name, formats=tuple(args.formats), config=config,
                          verify=not args.no_verify, tolerance=args.tolerance, source=str(args.checkpoint))
    meta = json.loads(Path(files["metadata"]).read_text())
    for kind, path in files.items():
        print(f"{kind:12s} {path}")
    if meta.get("verification_max_abs_error"):
        errors = ", ".join(f"{k} {v:.2e}" for k, v in meta["verification_max_abs_error"].items())
        print(f"verified against torch on 4096 observations (max abs error): {errors}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
