"""What the commands print: MJX's probe for the optional Warp backend ("Failed to import warp:
No module named 'warp'", once per process) is kept out of their output; other warnings are not."""

import os
import pathlib
import subprocess
import sys

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
WARP_LINES = ("Failed to import warp", "Failed to import mujoco_warp")


def run(*argv):
  env = {**os.environ, "JAX_PLATFORMS": "cpu"}
  return subprocess.run([sys.executable, *argv], capture_output=True, text=True, cwd=REPO, env=env, timeout=300)


@pytest.mark.parametrize("argv", [
    ("-c", "import mjxbiped, mujoco.mjx"),
    ("-c", "from mjxbiped import robots; import mujoco.mjx.warp as w; assert not w.WARP_INSTALLED"),
    ("eval.py", "--help"),
], ids=["import", "warp-module", "eval-help"])
def test_no_warp_probe_lines(argv):
  r = run(*argv)
  assert r.returncode == 0, r.stderr[-2000:]
  for line in WARP_LINES:
    assert line not in r.stdout + r.stderr


def test_other_output_stays_visible():
  r = run("-c", "import warnings, mjxbiped, mujoco.mjx; print('printed'); warnings.warn('warned')")
  assert r.returncode == 0, r.stderr[-2000:]
  assert r.stdout.strip() == "printed"
  assert "UserWarning: warned" in r.stderr
  assert "Failed to import" not in r.stdout + r.stderr


def test_import_stays_cheap():
  r = run("-c", "import sys, mjxbiped; assert 'mujoco' not in sys.modules and 'jax' not in sys.modules")
  assert r.returncode == 0, r.stderr[-2000:]
