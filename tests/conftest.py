"""Settings of a test run: one persistent XLA compilation cache per run, in the environment
so that the tests' subprocesses and pytest-xdist's workers share it, and programs identical
in HLO but traced from different closures (replays, tracking, evaluation) compile once."""
import os
import shutil
import tempfile

# A worker inherits the controller's environment, and so the controller's folder.
CACHE = os.environ.get("MJXBIPED_TEST_XLA_CACHE") or tempfile.mkdtemp(prefix="mjxbiped-xla-")
os.environ["MJXBIPED_TEST_XLA_CACHE"] = os.environ["JAX_COMPILATION_CACHE_DIR"] = CACHE
os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
os.environ["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"] = "0"


def pytest_sessionfinish(session, exitstatus):
  if not hasattr(session.config, "workerinput"):  # the controller, once every worker is done
    shutil.rmtree(CACHE, ignore_errors=True)


# The modules that cost the most (core-seconds on a 2-core CPU, mostly compiling), costliest
# first. pytest-xdist (--dist loadfile, in collection order) hands each module to one worker
# whole, so a module's fixtures are built once; starting the longest first leaves the short
# modules to even out the workers at the end. Modules not listed follow, as collected.
COSTLIEST = ("test_learn", "test_batch_shrink", "test_checkpoint", "test_speed", "test_walk", "test_distributed",
             "test_walk3d", "test_learn3d", "test_sharding", "test_c_replay", "test_robots", "test_terrain",
             "test_eval_falls", "test_timestep")


def pytest_collection_modifyitems(items):
  rank = {name: i for i, name in enumerate(COSTLIEST)}
  items.sort(key=lambda item: rank.get(item.module.__name__.rpartition(".")[2], len(COSTLIEST)))
