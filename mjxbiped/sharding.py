"""The learner batch spread over devices with JAX's own sharding: a 1-D mesh over the learner
axis, every array leaf split along its leading (learner) axis. Learners never interact, so the
jitted program needs no communication (XLA's partitioner inserts none; see tests).

A batch that does not divide the device count is padded with copies of its last learner,
which run like any other and are dropped from every result. Several hosts join through
`jax.distributed.initialize` (`init_distributed`); the mesh then spans every process's
devices, each process puts its own shards, and `gather` brings the whole batch to each.
"""

from __future__ import annotations

import jax
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec

AXIS = "learners"


def init_distributed(coordinator: str | None = None, num_processes: int | None = None,
                     process_id: int | None = None, peer_timeout_s: int = 100):
  """Joins a multi-host run; arguments left None are found from the environment (SLURM,
  Open MPI, TPU pods) as `jax.distributed.initialize` does. A process that has not been heard
  from for `peer_timeout_s` ends the run in every other process with an error naming it."""
  jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes, process_id=process_id,
                             heartbeat_timeout_seconds=peer_timeout_s)


def mesh(num_devices: int | None = None) -> Mesh:
  """A mesh over all devices (of every process), or the first `num_devices`."""
  devices = jax.devices()
  if num_devices is not None:
    if not 1 <= num_devices <= len(devices):
      raise ValueError(f"--devices must lie in [1, {len(devices)}] (devices here), got {num_devices}")
    devices = devices[:num_devices]
  return Mesh(np.asarray(devices), (AXIS,))


def cpu_mesh(num_devices: int) -> Mesh:
  """A mesh over the first `num_devices` of this host's CPU devices (their count is set
  before JAX starts: `jax.config.update("jax_num_cpu_devices", N)`)."""
  cpus = jax.local_devices(backend="cpu")
  if not 1 <= num_devices <= len(cpus):
    raise ValueError(f"tail_devices must lie in [1, {len(cpus)}] (CPU devices in this process), got {num_devices}")
  return Mesh(np.asarray(cpus[:num_devices]), (AXIS,))


def padded_size(n: int, m: Mesh) -> int:
  return -(-n // m.size) * m.size


def put(tree, m: Mesh):
  """`tree` on the mesh: every array leaf split along its leading (learner) axis; non-array
  leaves (static model fields) stay as they are."""
  split = NamedSharding(m, PartitionSpec(AXIS))

  def one(x):
    if not isinstance(x, jax.Array):
      return x
    if jax.process_count() == 1:
      return jax.device_put(x, split)
    if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):  # typed keys travel as their data
      return jax.random.wrap_key_data(one(jax.random.key_data(x)), impl=jax.random.key_impl(x))
    host = np.asarray(jax.device_get(x))  # every process holds the same full value
    return jax.make_array_from_callback(host.shape, split, lambda idx: host[idx])
  return jax.tree.map(one, tree)


def gather(tree):
  """The whole batch as numpy on this process (all processes' shards)."""
  if jax.process_count() == 1:
    return jax.device_get(tree)
  is_key = lambda x: isinstance(x, jax.Array) and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key)
  got = multihost_utils.process_allgather(jax.tree.map(lambda x: jax.random.key_data(x) if is_key(x) else x, tree),
                                          tiled=True)
  return jax.tree.map(lambda x, g: jax.random.wrap_key_data(g, impl=jax.random.key_impl(x)) if is_key(x) else g, tree, got)
