#!/usr/bin/env bash
# Create .venv/ in the repository root and install pinned dependencies (torch first), then the
# project itself in editable mode. Idempotent: re-running only installs what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
TORCH_VERSION=2.13.0
if [ ! -x .venv/bin/python ]; then
  echo "[setup] creating .venv with $($PYTHON --version)"
  "$PYTHON" -m venv .venv
fi
PIP=(.venv/bin/python -m pip --disable-pip-version-check -q)
if ! .venv/bin/python -c "import torch, sys; sys.exit(torch.__version__.split('+')[0] != '$TORCH_VERSION')" 2>/dev/null; then
  echo "[setup] installing torch==$TORCH_VERSION (CPU build)"
  "${PIP[@]}" install "torch==$TORCH_VERSION"
fi
echo "[setup] installing pinned requirements"
"${PIP[@]}" install -r requirements.txt
echo "[setup] installing siamsa (editable)"
"${PIP[@]}" install --no-deps --no-build-isolation -e .
.venv/bin/siamsa --version
