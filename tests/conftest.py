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
# stalled (docs/hardware.md; ``make test`` runs the two parts one after the other). A
# plain ``pytest`` that collects both without a ``-m`` choice runs the rest here and
# the real-time tests in a second pytest process at the end, with the exit status of
# both.


def pytest_collection_modifyitems(config, items):
    if config.getoption("markexpr") or config.getoption("collectonly"):
        return  # the caller chose what runs
    realtime = [i for i in items if i.get_closest_marker("realtime")]
    if not realtime or len(realtime) == len(items):
        return
    config.stash[_DEFERRED] = [i.nodeid for i in realtime]
    items[:] = [i for i in items if not i.get_closest_marker("realtime")]
    config.hook.pytest_deselected(items=realtime)


def pytest_sessionfinish(session, exitstatus):
    ids = session.config.stash.get(_DEFERRED, None)
    if not ids or exitstatus == pytest.ExitCode.INTERRUPTED:
        return
    import subprocess
    import sys

    print(f"\n{len(ids)} real-time tests in a pytest process of their own:", flush=True)
    rc = subprocess.call(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *ids],
        cwd=session.config.rootpath,
    )
    if rc != 0 and session.exitstatus == 0:
        session.exitstatus = rc


_DEFERRED = pytest.StashKey[list]()
