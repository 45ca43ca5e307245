"""The batch API: same results as single runs, distinct draws, bounded output."""

from dataclasses import replace

import numpy as np
import pytest

from rapm.errors import ParameterError
from rapm.experiments.batch import run_batch, seeded
from rapm.experiments.run import Experiment, run
from rapm.simulation.result import METRIC_KEYS, metrics
from rapm.simulation.scenario import REALISTIC
from rapm.studies.reproduce import PAPER_CONTROLLERS


def _base():
    kind, opts = PAPER_CONTROLLERS["coordination_pinv"]
    return Experiment(controller=kind, controller_options=dict(opts), scenario=REALISTIC)


def _strip(m):
    return {k: v for k, v in m.items() if k not in ("index", "seed", "result")}


def test_batch_equals_single_runs():
    exps = [
        *seeded(_base(), 3, root_seed=1),
        replace(_base(), controller="apd", controller_options={}),
    ]
    exps.append(replace(exps[0], engine="python"))
    out = run_batch(exps, workers=2)
    assert [m["index"] for m in out] == list(range(len(exps)))
    for e, m in zip(exps, out, strict=True):
        assert m["seed"] == e.seed
        assert _strip(m) == metrics(run(e))
        assert set(METRIC_KEYS) <= set(m)
    assert _strip(out[0]) == _strip(out[-1])  # python engine in a batch: same numbers


def test_seeds_give_distinct_draws():
    exps = seeded(_base(), 4, root_seed=3)
    assert len({e.seed for e in exps}) == 4
    assert [e.seed for e in exps] == [e.seed for e in seeded(_base(), 4, root_seed=3)]
    out = run_batch(exps, workers=2)
    assert len({m["rms_task_error_m"] for m in out}) == 4


def test_keep_series_and_options():
    exps = seeded(_base(), 2, root_seed=5)
    lean = run_batch(exps, workers=2)
    assert all("result" not in m for m in lean)
    full = run_batch(exps, workers=1, keep_series=True, internal_torque=True, after=0.3)
    for e, m in zip(exps, full, strict=True):
        r = run(e)
        np.testing.assert_array_equal(m["result"].tau, r.tau)
        assert m["window_start_s"] == 0.3 and "rms_internal_torque_Nm" in m
    # a builder function and a progress callback
    done = []
    out = run_batch(lambda i: exps[i], n=2, workers=2, progress=done.append)
    assert sum(done) == 2 and [_strip(m) for m in out] == [_strip(m) for m in lean]


def test_process_backend():
    exps = seeded(_base(), 2, root_seed=9)
    out = run_batch(exps, workers=2, backend="processes")
    assert [_strip(m) for m in out] == [_strip(m) for m in run_batch(exps, workers=1)]


def test_bad_arguments():
    with pytest.raises(ParameterError):
        run_batch([_base()], backend="gpu")
    with pytest.raises(ParameterError):
        run_batch(lambda i: _base())
    with pytest.raises(ParameterError):
        run_batch(["not an experiment"])
    with pytest.raises(ParameterError):
        seeded(_base(), -1)
