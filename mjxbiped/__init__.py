"""mjxbiped: batched bipedal walking with Virtual Model Control and CMAC Q-learning on MuJoCo MJX."""

import os

# On CPU, Eigen's multi-threaded kernels make float results depend on the batch around a
# learner (and on the device count); single-threaded ones make every learner's run the same
# in any batch and on any number of devices, at no measured cost (bench notes). Set before
# JAX starts its backend; an explicit setting in XLA_FLAGS wins.
if "xla_cpu_multi_thread_eigen" not in os.environ.get("XLA_FLAGS", ""):
  os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false").strip()
