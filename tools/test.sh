#!/usr/bin/env bash
# Set up (system packages, venv, project) and run every test: pytest (the vcan tests run
# under User-Mode Linux where the kernel has no CAN), the rule checks and test cases, ruff.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
status=0
.venv/bin/python -m pytest -q -p no:cacheprovider "$@" || status=$?
if [[ $status -eq 5 ]]; then
  echo "test.sh: pytest collected no tests" >&2
  exit 1
fi
if compgen -G "rules/*.clp" >/dev/null; then
  .venv/bin/supervisor rules check rules/ || status=1
  .venv/bin/supervisor rules test rules/ || status=1
fi
.venv/bin/ruff check supervisor hil benchmarks can_dbc || status=1
exit $status
