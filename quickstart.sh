#!/usr/bin/env bash
# One command to set up torchquad in ./.venv and run something:
#   ./quickstart.sh            train the seed task (paper preset), evaluate, plot  -> runs/<name>/
#   ./quickstart.sh fast       the same with the fast preset (seconds instead of minutes)
#   ./quickstart.sh test       run the test suite
# Extra arguments after the first are passed on (training overrides or pytest arguments).
set -euo pipefail
cd "$(dirname "$0")"
mode="${1:-train}"; shift || true

# torch first, pinned: on this project's machines `torch==2.13.0` resolves to a local CPU wheel. Elsewhere,
# set TORCH_INDEX=https://download.pytorch.org/whl/cpu to avoid downloading a multi-GB CUDA build.
TORCH_SPEC="${TORCH_SPEC:-torch==2.13.0}"
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
PY=.venv/bin/python
if ! "$PY" -c "import torch" 2>/dev/null; then
  "$PY" -m pip install -q ${TORCH_INDEX:+--index-url "$TORCH_INDEX"} "$TORCH_SPEC"
fi
"$PY" -m pip install -q -e ".[recipes,export,test]"

case "$mode" in
  train) exec "$PY" -m recipes.ppo_navigation "$@" ;;
  fast)  exec "$PY" -m recipes.ppo_navigation preset=fast "$@" ;;
  test)  exec "$PY" -m pytest -q "$@" ;;
  *) echo "usage: ./quickstart.sh [train|fast|test] [args...]" >&2; exit 2 ;;
esac
