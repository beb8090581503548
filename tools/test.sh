#!/usr/bin/env bash
# Set up (system packages, venv, project; quick when already done) and run every check:
# pytest (tests marked vcan run on real SocketCAN, under User-Mode Linux where the kernel has
# no CAN: see tests/vcan_plugin.py), the CLIPS rule checks and rule test cases when rules/ has
# .clp files, ruff and mypy. Extra arguments go to pytest. Exit status is non-zero if any failed,
# and pytest collecting no test (its exit 5) counts as a failure.
set -euo pipefail
cd "$(dirname "$0")/.."

bash tools/setup.sh
# The UML runner compiles a small LD_PRELOAD shim (tools/uml/xstate_shim.c) at each boot.
if ! command -v cc >/dev/null 2>&1 || [[ ! -f /usr/include/dlfcn.h ]]; then
  if [[ $(id -u) -eq 0 ]] && command -v apt-get >/dev/null; then
    echo "test.sh: installing gcc libc6-dev (for the UML shim)" >&2
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      gcc libc6-dev >/dev/null
  else
    echo "test.sh: no C compiler: the vcan tests under UML will not run (apt-get install gcc libc6-dev)" >&2
  fi
fi

failed=()
# Two pytest runs. First the vcan tests alone (one User-Mode Linux boot where the kernel has no
# CAN): their real-time bench must have the machine to itself, or its step overruns and a
# restarted supervisor's start-up measure the load, not the code. Then everything else on
# every core (pytest-xdist; PYTEST_WORKERS=0 runs in this process; --dist loadgroup keeps the
# tests of one xdist_group, such as the real Ray cluster's, on one worker so its cluster and
# fixtures start once). Extra arguments go to both.
vcan=0
.venv/bin/python -m pytest -q -p no:cacheprovider -m vcan "$@" || vcan=$?
rest=0
dist=()
[[ ${PYTEST_WORKERS:-auto} == 0 ]] || dist=(--dist loadgroup)
.venv/bin/python -m pytest -q -p no:cacheprovider -m "not vcan" -n "${PYTEST_WORKERS:-auto}" \
  "${dist[@]}" "$@" || rest=$?
if [[ $vcan -eq 5 && $rest -eq 5 ]]; then
  echo "test.sh: pytest collected no tests" >&2; failed+=("pytest (no tests)")
else
  [[ $vcan -eq 0 || $vcan -eq 5 ]] || failed+=("pytest vcan (exit $vcan)")
  [[ $rest -eq 0 || $rest -eq 5 ]] || failed+=("pytest (exit $rest)")
fi

if [[ -d rules ]] && [[ -n $(find rules -name '*.clp' -print -quit) ]]; then
  .venv/bin/supervisor rules check rules/ || failed+=("supervisor rules check")
  .venv/bin/supervisor rules test rules/ || failed+=("supervisor rules test")
fi

.venv/bin/ruff check supervisor hil tests benchmarks || failed+=("ruff")
.venv/bin/python -m mypy || failed+=("mypy")  # files: pyproject.toml [tool.mypy]

if ((${#failed[@]})); then
  echo "test.sh: FAILED: ${failed[*]}" >&2
  exit 1
fi
echo "test.sh: all checks passed"
