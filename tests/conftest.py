import atexit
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


class _Cores:
    """In a worker process (pytest-xdist): its hold on the cores, a lock file shared by the
    workers. A test holds it shared, a ``realtime`` one exclusive. A turnstile lock goes first, so
    that a real-time test waiting for the running tests to end is not overtaken by the next ones."""

    def __init__(self) -> None:
        self.file = None
        self.mode = None  # fcntl.LOCK_SH or LOCK_EX while held

    def hold(self, mode: int) -> None:
        if self.mode == mode:
            return
        self.release()  # never wait for the turnstile while holding the cores: that would deadlock
        folder = os.environ["LYAPOPT_TEST_LOCKS"]
        self.file = open(os.path.join(folder, "cores"), "a")
        with open(os.path.join(folder, "turnstile"), "a") as turnstile:
            fcntl.flock(turnstile, fcntl.LOCK_EX)
            try:
                fcntl.flock(self.file, mode)
            finally:
                fcntl.flock(turnstile, fcntl.LOCK_UN)
        self.mode = mode

    def share(self) -> None:
        """Exclusive to shared. flock(2) converts by releasing first: a real-time test of another
        worker waiting for all the cores may take them in between, and then this one waits for it
        to end (no deadlock: it holds nothing meanwhile)."""
        if self.mode == fcntl.LOCK_EX:
            fcntl.flock(self.file, fcntl.LOCK_SH)
            self.mode = fcntl.LOCK_SH

    def release(self) -> None:
        if self.file is not None:
            self.file.close()  # closing the file drops its lock
        self.file, self.mode = None, None


_CORES = _Cores()


def _realtime(item) -> bool:
    return item is not None and item.get_closest_marker("realtime") is not None


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """A test marked ``realtime`` (it drives ROS processes against the wall clock) runs while no
    other worker runs a test: beside a compiling worker the P3 closed loop over ROS slipped five
    1 s periods (t_conv 74.86 s for the simulator's 69.83 s) in one of five suite runs. A worker
    keeps all the cores from one real-time test to the next (tests/test_deploy_ros.py runs seven
    in a row), where the others would start a test between them for it to wait on."""
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        yield
        return
    _CORES.hold(fcntl.LOCK_EX if _realtime(item) else fcntl.LOCK_SH)
    try:
        yield
    finally:
        if not (_realtime(nextitem) and _CORES.mode == fcntl.LOCK_EX):
            _CORES.release()


@pytest.fixture
def wall_clock_done():
    """A ``realtime`` test calls it once its processes are done: its hold on the cores becomes a
    shared one (:meth:`_Cores.share`), so that the other workers run beside the checks that follow
    (a re-simulation, a compare), which keep no time."""
    return _CORES.share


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
