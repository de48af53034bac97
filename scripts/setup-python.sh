#!/usr/bin/env bash
# Creates the project-local Python environment `.venv` at the repository root
# with the pinned packages of scripts/requirements.txt. The policy runtime finds
# ONNX Runtime's shared library inside this environment, and the Python
# cross-check test runs its interpreter. Idempotent: when the environment
# already has exactly these requirements installed, it returns at once.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
req="$root/scripts/requirements.txt"
stamp="$venv/.hhma-requirements"

if [[ -x "$venv/bin/python" && -f "$stamp" ]] && cmp -s "$req" "$stamp"; then
    echo "setup-python: $venv is up to date"
    exit 0
fi

python="${PYTHON:-python3}"
if ! command -v "$python" >/dev/null 2>&1; then
    echo "setup-python: $python not found; install Python 3 (with the venv module) first" >&2
    exit 2
fi

if [[ ! -x "$venv/bin/python" ]]; then
    "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --disable-pip-version-check --quiet -r "$req"
cp "$req" "$stamp"
echo "setup-python: installed $(grep -v '^#' "$req" | tr '\n' ' ')into $venv"
