import numpy as np
import pytest

import rapm


@pytest.fixture(params=rapm.preset_names())
def mechanism(request):
    """Every shipped mechanism."""
    return rapm.load_mechanism(request.param)


@pytest.fixture
def shang():
    return rapm.load_mechanism("shang2009")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def fivebar():
    return rapm.load_mechanism("fivebar")


# ---------------------------------------------------------------- real-time tests
# The real-time hardware tests (marker ``realtime``) run in a pytest process of their
# own: in a process that has run the rest of the suite first, their SCHED_FIFO loops
# stalled (docs/hardware.md; ``make test`` runs the two parts one after the other), and
# they pin their two processes to CPUs 0 and 1, which parallel workers would load. A
# plain ``pytest`` that collects both without a ``-m`` choice runs the rest here and
# the real-time tests in a second pytest process at the end, with the exit status of
# both. Under pytest-xdist (``-n``) the workers never run them; the controlling process
# runs ``-m realtime`` over the same paths once the workers are done.


def _worker(config) -> bool:
    return hasattr(config, "workerinput")


def _distributing(config) -> bool:
    return config.pluginmanager.has_plugin("dsession")


def _chosen(config) -> bool:
    return bool(config.getoption("markexpr")) or bool(config.getoption("collectonly"))


def pytest_collection_modifyitems(config, items):
    if _chosen(config):
        return  # the caller chose what runs
    realtime = [i for i in items if i.get_closest_marker("realtime")]
    if not realtime or (len(realtime) == len(items) and not _worker(config)):
        return
    if not _worker(config):
        config.stash[_DEFERRED] = [i.nodeid for i in realtime]
    items[:] = [i for i in items if not i.get_closest_marker("realtime")]
    config.hook.pytest_deselected(items=realtime)


def pytest_sessionfinish(session, exitstatus):
    config = session.config
    if _worker(config) or exitstatus == pytest.ExitCode.INTERRUPTED:
        return
    if _distributing(config) and not _chosen(config):
        keyword = config.getoption("keyword")
        args = ["-m", "realtime", *(["-k", keyword] if keyword else []), *config.args]
        cwd = config.invocation_params.dir  # config.args are relative to it
    else:
        ids = config.stash.get(_DEFERRED, None)
        if not ids:
            return
        args, cwd = ids, config.rootpath  # node ids are relative to the root
    import subprocess
    import sys

    print("\nthe real-time tests in a pytest process of their own:", flush=True)
    rc = subprocess.call(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args],
        cwd=cwd,
    )
    if rc not in (0, pytest.ExitCode.NO_TESTS_COLLECTED) and session.exitstatus == 0:
        session.exitstatus = rc


_DEFERRED = pytest.StashKey[list]()
