#!/usr/bin/env bash
# Set up (venv + project) and fly the main job: a 3-aircraft V formation on the bench.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
exec .venv/bin/hil-bench fly v3 --out out/v3 "$@"
