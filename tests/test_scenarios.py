"""Scenarios: which mismatch a plant has, seeded draws, and bit-for-bit repeatability."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from rapm.control.wrappers import OneSampleDelay, TorqueSaturation
from rapm.errors import ParameterError
from rapm.experiments.run import Experiment, build, run
from rapm.simulation.result import SERIES
from rapm.simulation.rigid import RigidPlant
from rapm.simulation.scenario import (
    _PART_FIELDS,
    IDEAL,
    PARTS,
    REALISTIC,
    Scenario,
    from_spec,
    only,
)
from rapm.simulation.wrappers import QuantizedEncoders

INERTIAL = (
    "active_mass",
    "active_com",
    "active_inertia",
    "rotor_inertia",
    "passive_mass",
    "passive_com",
    "passive_inertia",
)
FRICTION = ("coulomb_friction", "viscous_friction")
GEOMETRY = ("base", "active_length", "passive_length")


def _fields(params, names):
    return [[getattr(c, f) for f in names] for c in params.chains]


def _neutral(field):
    return getattr(IDEAL, field)


# ------------------------------------------------------------------- specs
def test_realistic_has_every_part():
    assert REALISTIC.active_parts() == list(PARTS)
    assert IDEAL.active_parts() == []
    assert from_spec("realistic") is REALISTIC and from_spec("ideal") is IDEAL


@pytest.mark.parametrize("part", PARTS)
def test_realistic_minus_part_has_every_part_but_that_one(part):
    sc = from_spec(f"realistic-{part}")
    assert sc.active_parts() == [p for p in PARTS if p != part]
    for p, fields in _PART_FIELDS.items():
        for f in fields:
            expect = _neutral(f) if p == part else getattr(REALISTIC, f)
            assert getattr(sc, f) == expect, (p, f)


def test_realistic_delay_in_particular():
    sc = from_spec("realistic-delay")
    assert sc.delay_samples == 0
    assert sc.torque_limit == 60.0 and sc.encoder_resolution == 2 * math.pi / 2**17
    assert "delay" not in sc.active_parts() and len(sc.active_parts()) == len(PARTS) - 1


@pytest.mark.parametrize("part", PARTS)
def test_only_part_has_exactly_that_part(part):
    sc = only(part)
    assert sc.active_parts() == [part]
    assert sc.name == part
    for p, fields in _PART_FIELDS.items():
        for f in fields:
            expect = getattr(REALISTIC, f) if p == part else _neutral(f)
            assert getattr(sc, f) == expect, (p, f)


def test_comma_list_of_parts():
    sc = from_spec("friction,delay")
    assert sorted(sc.active_parts()) == ["delay", "friction"]
    assert from_spec(" quantization , saturation ").active_parts() == [
        "quantization",
        "saturation",
    ]


@pytest.mark.parametrize(
    ("spec", "named"),
    [
        ("realistic-wind", "realistic-wind"),
        ("friction,wind", "wind"),
        ("nonsense", "nonsense"),
        ("", "scenario"),
    ],
)
def test_bad_spec_is_refused_naming_it(spec, named):
    with pytest.raises(ParameterError) as ei:
        from_spec(spec)
    assert ei.value.field == "scenario"
    assert named in str(ei.value)


def test_only_refuses_unknown_part():
    with pytest.raises(ParameterError, match="wind"):
        only("wind")


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("parameter_error", -0.1),
        ("friction_error", float("nan")),
        ("stribeck_ratio", 0.5),
        ("delay_samples", 2),
        ("torque_limit", 0.0),
        ("encoder_resolution", -1.0),
    ],
)
def test_bad_scenario_field_is_refused_naming_it(field, value):
    with pytest.raises(ParameterError) as ei:
        Scenario(**{field: value})
    assert ei.value.field == f"scenario.{field}"


def test_settings_are_json_friendly():
    s = IDEAL.settings()
    assert s["torque_limit"] is None  # inf is not JSON
    assert REALISTIC.settings()["torque_limit"] == 60.0
    assert set(s) == {f.name for f in dataclasses.fields(Scenario)}


# ------------------------------------------------------------------- draws
def test_ideal_scenario_gives_the_nominal_plant_exactly(shang):
    for seed in (0, 1, 12345):
        true = IDEAL.true_mechanism(shang, seed)
        np.testing.assert_array_equal(true.P, shang.P)
        assert true.me == shang.me
        for a, b in zip(true.params.chains, shang.params.chains, strict=True):
            assert a == b


def test_same_seed_same_plant_different_seed_different_plant(shang):
    a = REALISTIC.true_mechanism(shang, 7)
    b = REALISTIC.true_mechanism(shang, 7)
    c = REALISTIC.true_mechanism(shang, 8)
    np.testing.assert_array_equal(a.P, b.P)
    assert a.me == b.me
    assert not np.array_equal(a.P, c.P)
    # every drawn quantity differs between the seeds
    for f in INERTIAL + FRICTION + GEOMETRY:
        assert _fields(a.params, [f]) != _fields(c.params, [f]), f


def test_draws_have_the_stated_sizes(shang):
    """Over many seeds the relative mass errors have about the stated 10 % spread and
    the base errors about 0.3 mm (a loose statistical check, seeded)."""
    rel, base = [], []
    for seed in range(60):
        p = REALISTIC.true_parameters(shang.params, seed)
        for c, c0 in zip(p.chains, shang.params.chains, strict=True):
            rel.append(c.active_mass / c0.active_mass - 1)
            base.append(np.subtract(c.base, c0.base))
    assert 0.07 < np.std(rel) < 0.13
    assert 0.2e-3 < np.std(base) < 0.4e-3


def test_each_part_draws_from_its_own_stream(shang):
    """Switching one effect off leaves the others' draws unchanged (the ablation needs
    it): the parameter draw does not depend on friction or calibration being on."""
    seed = 3
    full = REALISTIC.true_parameters(shang.params, seed)
    no_fric = from_spec("realistic-friction").true_parameters(shang.params, seed)
    no_par = from_spec("realistic-parameters").true_parameters(shang.params, seed)
    no_cal = from_spec("realistic-calibration").true_parameters(shang.params, seed)
    nominal = shang.params
    # friction off: inertial parameters and geometry as in the full draw
    assert _fields(no_fric, INERTIAL) == _fields(full, INERTIAL)
    assert _fields(no_fric, GEOMETRY) == _fields(full, GEOMETRY)
    assert no_fric.end_effector_mass == full.end_effector_mass
    assert _fields(no_fric, FRICTION) == _fields(nominal, FRICTION)
    # parameters off: friction and geometry as in the full draw
    assert _fields(no_par, FRICTION) == _fields(full, FRICTION)
    assert _fields(no_par, GEOMETRY) == _fields(full, GEOMETRY)
    assert _fields(no_par, INERTIAL) == _fields(nominal, INERTIAL)
    # calibration off: geometry nominal; the COM bound min(com, l) is the only coupling
    assert _fields(no_cal, FRICTION) == _fields(full, FRICTION)
    assert _fields(no_cal, GEOMETRY) == _fields(nominal, GEOMETRY)
    assert _fields(no_cal, INERTIAL) == _fields(full, INERTIAL)
    # a single part on draws the same values as in the full scenario
    assert _fields(only("friction").true_parameters(nominal, seed), FRICTION) == _fields(
        full, FRICTION
    )


# -------------------------------------------------------------- wrapping
def test_wrapping_follows_the_parts(shang):
    p = RigidPlant(shang)
    assert IDEAL.wrap_plant(p) is p
    assert isinstance(REALISTIC.wrap_plant(p), QuantizedEncoders)
    assert only("delay").wrap_plant(p) is p
    _, _, ctl = build(Experiment(controller="apd", scenario=REALISTIC), shang)
    assert isinstance(ctl, TorqueSaturation) and isinstance(ctl.inner, OneSampleDelay)
    _, _, ctl = build(Experiment(controller="apd", scenario=only("saturation")), shang)
    assert isinstance(ctl, TorqueSaturation) and not isinstance(ctl.inner, OneSampleDelay)
    _, _, ctl = build(Experiment(controller="apd"), shang)
    assert not isinstance(ctl, (TorqueSaturation, OneSampleDelay))


def test_quantized_encoders_read_multiples_of_the_resolution(shang):
    res = 2 * math.pi / 2**17
    q = QuantizedEncoders(RigidPlant(shang), res)
    q.reset(np.array([0.291, 0.252]), np.zeros(2))
    qa = q.measure()
    np.testing.assert_allclose(qa / res, np.round(qa / res), atol=1e-6)
    assert np.max(np.abs(qa - q.plant.measure())) <= res / 2 + 1e-15


# ---------------------------------------------------------- repeatability
@pytest.mark.parametrize(
    ("kind", "opts"), [("apd", {}), ("coordination", {"map": "pinv"})], ids=["apd", "coord"]
)
def test_same_seed_gives_bit_identical_runs(shang, kind, opts):
    exp = Experiment(controller=kind, controller_options=opts, scenario=REALISTIC, seed=11)
    a, b = run(exp, shang), run(exp, shang)
    assert a.stable and b.stable
    for k in SERIES:
        assert np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True), k
    assert a.settings == b.settings
    c = run(dataclasses.replace(exp, seed=12), shang)
    assert not np.array_equal(a.qe, c.qe)
    assert not np.array_equal(a.tau, c.tau)
    assert c.settings["experiment"]["seed"] == 12
