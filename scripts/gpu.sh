#!/usr/bin/env bash
# Runs a train.py preset or a bench/ script on a GPU machine that has Python 3.12 and jax with
# CUDA but not mujoco: installs the wheels carried in ./.whl into ./.site, then runs each job
# alone (runs sharing a GPU distort each other's timings), writing into $OUT (default /tmp/out).
#
#   bash scripts/gpu.sh train s1 --first-seed 50000        # python train.py --preset s1 ...
#   bash scripts/gpu.sh bench sweep_wall --settings ...    # python bench/sweep_wall.py ...
#
# A train job's run folder (checkpoints left out, or with KEEP_CHECKPOINTS=1 its last one, for a
# replay here) comes back as $OUT/<preset>.tgz, its log as $OUT/<preset>.log; a bench job writes
# where its --out says (give it a path under $OUT).
# The wheels: mujoco and mujoco-mjx 3.17.0 (cp312, manylinux x86_64), e.g. from
#   pip download --no-deps --only-binary=:all: --python-version 3.12 -d .whl mujoco==3.17.0 mujoco-mjx==3.17.0
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-/tmp/out}
mkdir -p "$OUT"
if ! python3 -c "import mujoco.mjx" 2>/dev/null; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target .site .whl/*.whl
  export PYTHONPATH=$PWD/.site:$PWD
fi
export PYTHONUNBUFFERED=1
kind=$1 name=$2
shift 2
case $kind in
  train)
    runs=$(mktemp -d)  # a warm machine keeps earlier calls' folders: start clean
    if [[ ${KEEP_CHECKPOINTS:-0} == 1 ]]; then
      python3 train.py --preset "$name" --out "$runs/$name" --keep-checkpoints 1 "$@" 2>&1 | tee "$OUT/$name.log"
      tar czf "$OUT/$name.tgz" -C "$runs" "$name"
    else
      python3 train.py --preset "$name" --out "$runs/$name" "$@" 2>&1 | tee "$OUT/$name.log"
      tar czf "$OUT/$name.tgz" --exclude=checkpoints -C "$runs" "$name"
    fi ;;
  bench)
    python3 "bench/$name.py" "$@" ;;
  *)
    echo "scripts/gpu.sh: the first argument is train or bench, got $kind" >&2; exit 2 ;;
esac
