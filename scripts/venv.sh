#!/usr/bin/env bash
# Creates ./.venv with Python >= 3.12 (jax 0.11 needs it) and installs mjxbiped with its pinned
# dependencies. Usage: bash scripts/venv.sh [test]   ("test" adds the test extra).
set -euo pipefail
cd "$(dirname "$0")/.."
ok() { "$@" -c 'import sys; sys.exit(sys.version_info < (3, 12))' 2>/dev/null; }
py=""
for cand in python3.12 python3.13 python3; do
  if command -v "$cand" >/dev/null && ok "$cand"; then py=$(command -v "$cand"); break; fi
done
if [ -z "$py" ] && command -v pyenv >/dev/null; then  # a system Python may be 3.11 while pyenv has 3.12
  for v in $(pyenv versions --bare | grep -E '^3\.(1[2-9])' | sort -rV); do
    cand="$(pyenv root)/versions/$v/bin/python3"
    if ok "$cand"; then py=$cand; break; fi
  done
fi
[ -n "$py" ] || { echo "scripts/venv.sh: no Python >= 3.12 found (tried python3.12, python3.13, python3, pyenv)" >&2; exit 1; }
if [ ! -x .venv/bin/python ] || ! ok .venv/bin/python; then
  rm -rf .venv
  "$py" -m venv .venv
fi
extra=""
[ "${1:-}" = "test" ] && extra="[test]"
.venv/bin/python -m pip install -q --disable-pip-version-check -e ".$extra"
