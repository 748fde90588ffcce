"""Settings of a test run: one persistent XLA compilation cache per run, in the environment
so that the tests' subprocesses share it, and programs identical in HLO but traced from
different closures (replays, tracking, evaluation) compile once."""
import os
import shutil
import tempfile

CACHE = tempfile.mkdtemp(prefix="mjxbiped-xla-")
os.environ["JAX_COMPILATION_CACHE_DIR"] = CACHE
os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
os.environ["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"] = "0"


def pytest_sessionfinish(session, exitstatus):
  shutil.rmtree(CACHE, ignore_errors=True)
