"""mjxbiped: batched bipedal walking with Virtual Model Control and CMAC Q-learning on MuJoCo MJX."""

import contextlib
import io
import os
import sys

# On CPU, Eigen's multi-threaded kernels make float results depend on the batch around a
# learner (and on the device count); single-threaded ones make every learner's run the same
# in any batch and on any number of devices, at no measured cost (bench notes). Set before
# JAX starts its backend; an explicit setting in XLA_FLAGS wins.
if "xla_cpu_multi_thread_eigen" not in os.environ.get("XLA_FLAGS", ""):
  os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false").strip()

# `import mujoco.mjx` probes for the optional Warp backend (not used here) and prints to stdout
# "Failed to import warp: No module named 'warp'" and "Failed to import mujoco_warp: No module
# named 'warp'" when it is not installed. Those two lines are dropped; anything else printed
# while mujoco.mjx.warp loads (another reason Warp failed, say) is passed on. The hook only
# wraps that module's loading when something imports it, so `import mjxbiped` stays cheap.
_WARP_ABSENT = tuple(f"Failed to import {m}: No module named 'warp'" for m in ("warp", "mujoco_warp"))


class _QuietWarpProbe:
  """A sys.meta_path finder, used once: finds mujoco.mjx.warp with the other finders and
  runs its module code with stdout captured, then writes back all but the Warp-absent lines."""

  name = "mujoco.mjx.warp"

  def find_spec(self, fullname, path=None, target=None):
    if fullname != self.name:
      return None
    sys.meta_path[:] = [f for f in sys.meta_path if f is not self]
    for finder in sys.meta_path:
      spec = finder.find_spec(fullname, path, target) if hasattr(finder, "find_spec") else None
      if spec is not None:
        break
    else:
      return None
    if spec.loader is not None and hasattr(spec.loader, "exec_module"):
      exec_module = spec.loader.exec_module

      def quiet_exec(module):
        buf = io.StringIO()
        try:
          with contextlib.redirect_stdout(buf):
            exec_module(module)
        finally:
          kept = [line for line in buf.getvalue().splitlines(keepends=True)
                  if line.rstrip("\n") not in _WARP_ABSENT]
          sys.stdout.write("".join(kept))

      spec.loader.exec_module = quiet_exec
    return spec


if "mujoco.mjx.warp" not in sys.modules:
  sys.meta_path.insert(0, _QuietWarpProbe())
