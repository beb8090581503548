#!/usr/bin/env bash
# Idempotent set-up for a fresh Debian 12 / Raspberry Pi OS Bookworm machine:
# system packages (as root, only those missing), a venv in .venv, the project in it (with the
# bench, the development tools and Ray, for the campaign tests on a real local Ray cluster).
set -euo pipefail
cd "$(dirname "$0")/.."
APT_PACKAGES=(python3-venv user-mode-linux kmod can-utils iproute2 systemd gcc libc6-dev)
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  if [[ $(id -u) -eq 0 ]]; then
    echo "setup: installing ${missing[*]}" >&2
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  else
    echo "setup: missing system packages (run as root to install): ${missing[*]}" >&2
  fi
fi
if [[ ! -x .venv/bin/python ]]; then
  python3 -m venv .venv
fi
# Ray (the 'ray' extra) only for campaigns on a Ray cluster and their tests: where it has no
# wheel (an odd platform) the rest still installs, and those tests skip (CI fails: .ci/run).
extras=hil,dev,ray
# reinstalled when pyproject.toml or the extras change
stamp=.venv/.installed-$( (cat pyproject.toml; echo "$extras") | sha1sum | cut -c1-12)
if [[ ! -f $stamp ]]; then
  .venv/bin/pip install -q --upgrade pip >/dev/null 2>&1 || true
  if ! .venv/bin/pip install -q -e ".[$extras]"; then
    echo "setup: ray did not install: installing without it (the Ray campaign tests skip)" >&2
    .venv/bin/pip install -q -e ".[hil,dev]"
  fi
  rm -f .venv/.installed-* && touch "$stamp"
fi
