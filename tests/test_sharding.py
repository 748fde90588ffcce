"""The learner batch sharded over devices: the same learners give the same results on 1 and 4
(CPU) devices, an uneven batch is padded and trimmed, and the partitioned program holds no
communication between devices."""

import json
import os
import pathlib
import subprocess
import sys

import pytest

from mjxbiped import experiment, sharding, walk

REPO = pathlib.Path(__file__).resolve().parents[1]

# Runs in a fresh process: the device count is fixed when JAX starts its backend.
SCRIPT = r"""
import json, re, sys
import jax, numpy as np
from mjxbiped import experiment, learn, sharding, walk
cfg = learn.Config(implementation="s1", max_trials=4, target_s=3.0)
who = experiment.Learners.grid([walk.Instance(), walk.Instance(mass_scale=1.1, ankle_control=False)], num_seeds=3)
out = {"devices": len(jax.devices())}
chunk_s = 1.0
for n in (1, 4):
  ln, info = experiment.run(cfg, who, chunk_s=chunk_s, devices=n)
  out[n] = dict(summary=experiment.summary(cfg, who, ln, info["dt"]), batch=info["batch"],
                curves=np.nan_to_num(ln.curve, nan=-1).tolist(), weights=float(np.abs(ln.agent.weights).sum()))
m = sharding.mesh(4)
env, ln, dt = experiment.setup(cfg, who.padded(8))
args = sharding.put((env, ln), m)
_, advance = learn.batch_fns(cfg, round(chunk_s / dt))  # the run's chunk program: no new compile
hlo = advance.lower(*args).compile().as_text()
out["collectives"] = sum(len(re.findall(k, hlo)) for k in ("all-gather", "all-reduce", "collective-permute", "all-to-all"))
out["shards"] = len(args[1].trial.addressable_shards)
json.dump(out, sys.stdout)
"""


@pytest.fixture(scope="module")
def four_devices():
  env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=4", "JAX_PLATFORMS": "cpu"}
  r = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env,
                     cwd=REPO)
  assert r.returncode == 0, r.stderr[-3000:]
  return json.loads(r.stdout.strip().splitlines()[-1])


def test_four_devices_equal_one(four_devices):
  assert four_devices["devices"] == 4
  one, four = four_devices["1"], four_devices["4"]
  assert one["curves"] == four["curves"] and one["weights"] == four["weights"]
  assert one["summary"] == four["summary"]
  assert any(r["trials_run"] > 1 for r in one["summary"])  # learners did run trials


def test_uneven_batch_is_padded_and_trimmed(four_devices):
  one, four = four_devices["1"], four_devices["4"]
  assert one["batch"] == 6 and four["batch"] == 8  # 6 learners on 4 devices: 2 copies added
  assert len(four["summary"]) == 6 and [r["learner"] for r in four["summary"]] == list(range(6))


def test_no_communication_between_devices(four_devices):
  assert four_devices["shards"] == 4 and four_devices["collectives"] == 0


def test_padded_learners():
  who = experiment.Learners.grid([walk.Instance(), walk.Instance(mass_scale=1.1)], num_seeds=3)
  p = who.padded(8)
  assert len(p) == 8 and p.cond[:6] == who.cond and p.cond[6:] == (1, 1) and p.seeds[6:] == (2, 2)
  assert sharding.padded_size(6, sharding.mesh(1)) == 6


def test_too_many_devices_refused():
  with pytest.raises(ValueError, match="--devices must lie in"):
    sharding.mesh(64)
