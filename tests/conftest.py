import atexit
import contextlib
import fcntl
import importlib.util
import os
import shutil
import tempfile

os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")


def _run_folder(variable: str, prefix: str) -> None:
    """A folder of this run in ``variable``, made by the first process (the worker processes and
    the commands they start inherit it) and removed when that process ends."""
    if variable not in os.environ:
        os.environ[variable] = tempfile.mkdtemp(prefix=prefix)
        atexit.register(shutil.rmtree, os.environ[variable], ignore_errors=True)


# the command line's compile cache (lyapopt._config.use_compile_cache): one folder per suite run,
# shared by the tests and the processes they start, never the user's own
_run_folder("LYAPOPT_COMPILE_CACHE", "lyapopt-test-compile-cache-")
# the lock files by which a real-time test has the cores to itself (pytest_runtest_protocol below)
_run_folder("LYAPOPT_TEST_LOCKS", "lyapopt-test-locks-")
# every program, not only those that took a second or more (JAX's default): the suite builds many
# small programs again in new closures and processes (test_stopping and test_look_again: 93 -> 76 s)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")

import hypothesis
import pytest

import lyapopt

lyapopt.configure()  # float64 and one CPU device per core, as the command line does
# the suite's own processes read and write that folder too: a test that builds the same program
# again (a new closure, another test's objective) loads it instead of compiling it
lyapopt._config.use_compile_cache()

hypothesis.settings.register_profile("ci", max_examples=60, deadline=None, derandomize=True)
hypothesis.settings.load_profile("ci")

ROS_MODULES = ("rclpy", "geometry_msgs", "nav_msgs", "rosgraph_msgs")


@pytest.hookimpl(optionalhook=True)  # pytest-xdist's hook: unknown where it is not installed
def pytest_xdist_auto_num_workers(config):
    """``-n auto`` (pyproject's addopts): one worker process per core this process may run on,
    at most 4 (each worker holds the programs it compiled, up to a few GB by the end)."""
    return max(1, min(len(os.sched_getaffinity(0)), 4))


_hold: dict = {}  # the lock file by which the running test holds the cores (a worker runs one test at a time)


@contextlib.contextmanager
def _cores(exclusive: bool):
    """In a worker process (pytest-xdist): a shared hold on the cores for a test, all of them for
    a ``realtime`` one. A turnstile lock goes first, so that a real-time test waiting for the
    running tests to end is not overtaken by the next ones."""
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        yield
        return
    folder = os.environ["LYAPOPT_TEST_LOCKS"]
    with open(os.path.join(folder, "turnstile"), "a") as turnstile, open(os.path.join(folder, "cores"), "a") as cores:
        fcntl.flock(turnstile, fcntl.LOCK_EX)
        try:
            fcntl.flock(cores, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        finally:
            fcntl.flock(turnstile, fcntl.LOCK_UN)
        _hold["cores"] = cores
        try:
            yield
        finally:
            _hold.pop("cores", None)
            fcntl.flock(cores, fcntl.LOCK_UN)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """A test marked ``realtime`` (it drives ROS processes against the wall clock) runs while no
    other worker runs a test: beside a compiling worker the P3 closed loop over ROS slipped five
    1 s periods (t_conv 74.86 s for the simulator's 69.83 s) in one of five suite runs."""
    with _cores(item.get_closest_marker("realtime") is not None):
        yield


@pytest.fixture
def wall_clock_done():
    """A ``realtime`` test calls it once its processes are done: its hold on the cores becomes a
    shared one, so that the other workers run beside the checks that follow (a re-simulation, a
    compare), which keep no time. flock(2) converts by releasing first: a real-time test of
    another worker waiting for all the cores may take them in between, and then this one waits
    for it to end (no deadlock: it holds nothing meanwhile)."""

    def share() -> None:
        if "cores" in _hold:
            fcntl.flock(_hold["cores"], fcntl.LOCK_SH)

    return share


def pytest_collection_modifyitems(config, items):
    """Tests marked ``ros`` are skipped, with the reason, where the ROS wheels are missing.

    ``find_spec`` looks the modules up without importing them: ``-m "not ros"`` never loads rclpy.
    """
    missing = [m for m in ROS_MODULES if importlib.util.find_spec(m) is None]
    if not missing:
        return
    skip = pytest.mark.skip(
        reason=f"needs the ROS wheels (pip install -e '.[deploy]'): {', '.join(missing)} missing"
    )
    for item in items:
        if item.get_closest_marker("ros") is not None:
            item.add_marker(skip)
