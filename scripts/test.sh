#!/usr/bin/env bash
# Sets up .venv if needed (torch 2.13.0 CPU first, then the project) and runs the test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
. .venv/bin/activate
python -c "import torch" 2>/dev/null || pip install -q torch==2.13.0
pip install -q -e ".[test]"
ruff check src tests benchmarks
python -m pytest -q "$@"
