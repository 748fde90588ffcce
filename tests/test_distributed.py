"""The multi-host path on one machine: a small learning batch as two processes (one CPU device
each, `jax.distributed` with a local coordinator). When one process is killed the other ends
within a bounded time, naming the lost process, and the two resumed from the checkpoint finish
with the summary one process gives."""

import json
import os
import pathlib
import signal
import socket
import subprocess
import sys
import time

REPO = pathlib.Path(__file__).resolve().parents[1]
# Limp-ankle learners fall within seconds: the run is ~26 s simulated in 2-s chunks, each checkpointed,
# long enough to kill mid-run (the walking ankle's learners would add 80 s of 100-s trials).
ARGS = ["--preset", "default", "--num-seeds", "4", "--ankle-control", "off", "--max-trials", "12", "--frozen-walk", "off",
        "--chunk-seconds", "2", "--checkpoint-every", "1"]
ENV = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1"}


def free_port() -> int:
  with socket.socket() as s:
    s.bind(("localhost", 0))
    return s.getsockname()[1]


def train(out, extra=(), log=None):
  return subprocess.Popen([sys.executable, str(REPO / "train.py"), *ARGS, "--out", str(out), *extra], cwd=REPO, env=ENV,
                          stdout=log or subprocess.DEVNULL, stderr=subprocess.STDOUT, text=True)


def two(out, logs, extra=()):
  port = free_port()
  return [train(out, ["--distributed", "--coordinator", f"localhost:{port}", "--num-processes", "2", "--process-id",
                      str(i), "--peer-timeout", "10", *extra], open(logs[i], "w")) for i in range(2)]


def summary(out):
  return json.loads((out / "summary.json").read_text())


def test_a_killed_process_ends_the_other_and_the_run_resumes_to_the_one_process_summary(tmp_path):
  alone = tmp_path / "alone"
  assert train(alone).wait(timeout=600) == 0
  out, logs = tmp_path / "run", [tmp_path / "p0.log", tmp_path / "p1.log"]
  procs = two(out, logs)
  deadline = time.monotonic() + 300
  while "sim       4 s" not in logs[1].read_text():  # past the compile, checkpoints written
    assert time.monotonic() < deadline and procs[1].poll() is None, logs[1].read_text()[-2000:]
    time.sleep(0.5)
  procs[1].send_signal(signal.SIGKILL)
  killed = time.monotonic()
  rc = procs[0].wait(timeout=120)  # it does not hang: the peer timeout is 10 s
  text = logs[0].read_text()
  assert rc != 0 and time.monotonic() - killed < 60, (rc, text[-2000:])
  # The coordination service names the lost process; where the loss surfaces in a collective
  # first, train.py's own error says so too (else the service ends the process itself).
  assert "Task 1 heartbeat timeout" in text, text[-3000:]
  assert not (out / "summary.json").exists()
  resumed = two(out, [tmp_path / "r0.log", tmp_path / "r1.log"], ["--resume"])
  assert [p.wait(timeout=600) for p in resumed] == [0, 0], (tmp_path / "r0.log").read_text()[-2000:]
  assert "resumed from checkpoint step" in (tmp_path / "r0.log").read_text()
  assert summary(out) == summary(alone)
  assert sorted(p.name for p in out.glob("summary.process*.json")) == ["summary.process0.json", "summary.process1.json"]
