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


# First in the collection, in this order. worksteal gives each worker a contiguous half of the
# collection and later moves the tail of a busy worker's queue to an idle one: a module cut there
# builds its module fixtures on both workers (test_learn's, the frozen target's runs, cost the
# most), and a long test moved there ends the suite alone (test_distributed, the longest).
FIRST = ("test_learn", "test_distributed")


def pytest_collection_modifyitems(items):
  rank = {name: i for i, name in enumerate(FIRST)}
  items.sort(key=lambda item: rank.get(item.module.__name__.rpartition(".")[2], len(FIRST)))
