"""Scenarios: how the simulated plant differs from the controllers' model.

A :class:`Scenario` is a frozen record of mismatch magnitudes; with a seed it draws
one *true* mechanism (parameters, friction, calibration) and says which sensor and
drive effects wrap the plant and the controller. Each random effect has its own
child stream of ``numpy.random.SeedSequence(seed)``, so switching one effect off
leaves the draws of the others unchanged (what an ablation needs).

``REALISTIC`` holds our **estimates** of a machine like the paper's (no published
values exist; see docs/scenarios.md):

=====================  =========================================  ====================
part                   what                                       realistic (estimate)
=====================  =========================================  ====================
``parameters``         inertial parameters x (1 + N(0, s))         s = 10 % (COMs 5 %)
``friction``           Coulomb, viscous x (1 + N(0, s)); Stribeck  s = 20 %, F_s = 1.3 F_c,
                       peak at rest                                v_s = 0.02 rad/s
``quantization``       encoder resolution                          2 pi / 2^17 rad
``delay``              computation delay                           1 sample
``saturation``         torque limit per actuator                   60 N m
``calibration``        base positions, link lengths, encoder       0.3 mm, 0.2 mm,
                       zero offsets + N(0, s)                      0.5 mrad
=====================  =========================================  ====================

The encoder-offset error (0.5 mrad, about ten counts of a 17-bit encoder: the
repeatability of homing to a reference mark) is an estimate, like the rest; it has
its own random stream, so it leaves every other draw unchanged.

``encoder_noise`` [rad] adds white Gaussian noise to every encoder reading (no part of
``realistic``; the ``sensor-noise`` scenario's), drawn per seed and chain from the
stream of an ``encoder_noise`` fault record (:func:`rapm.faults.kinds.stream`), so it
leaves every other draw unchanged too.

:data:`NAMED` holds the scenarios of the benchmark protocol besides ``ideal`` and
``realistic`` (docs/scenarios.md, "Named scenarios"), each one effect on the ideal plant:

=====================  ==================================================================
name                   what (estimates)
=====================  ==================================================================
``friction-mismatch``  the plant's friction differs from the model's exactly as in
                       ``realistic`` (the ``friction`` part alone): Coulomb and viscous
                       x (1 + N(0, 20 %)), a Stribeck peak 1.3 F_c over 0.02 rad/s
``sensor-noise``       white Gaussian noise of std 1e-4 rad (about two counts of a 17-bit
                       encoder) on every encoder reading, nothing else
=====================  ==================================================================
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from ..control.wrappers import OneSampleDelay, TorqueSaturation
from ..errors import ParameterError
from ..faults import MODES, Fault, Thresholds
from ..faults.tolerant import FaultTolerant
from ..mechanism import Mechanism
from ..mechanism.platform import PlatformMechanism
from ..model.parameters import MechanismParameters
from .plant_faults import apply_actuator_faults, apply_encoder_faults
from .platform_scenario import clip_factor, platform_true_parameters, rr_link_draws
from .wrappers import QuantizedEncoders

PARTS = ("parameters", "friction", "quantization", "delay", "saturation", "calibration")

#: Which fields each named part switches on.
_PART_FIELDS = {
    "parameters": ("parameter_error",),
    "friction": ("friction_error", "stribeck_ratio", "stribeck_velocity"),
    "quantization": ("encoder_resolution",),
    "delay": ("delay_samples",),
    "saturation": ("torque_limit",),
    "calibration": ("base_error", "length_error", "offset_error"),
}


@dataclass(frozen=True)
class Scenario:
    """Mismatch between plant and model (all zero/neutral: the ideal plant)."""

    name: str = "ideal"
    parameter_error: float = 0.0  # relative std of masses and inertias (COMs: half)
    friction_error: float = 0.0  # relative std of Coulomb and viscous coefficients
    stribeck_ratio: float = 1.0  # F_s / F_c of the plant
    stribeck_velocity: float = 0.0  # [rad/s]; 0 = no Stribeck term
    encoder_resolution: float = 0.0  # [rad]; 0 = exact encoders
    delay_samples: int = 0  # computation delay [samples]: 0 or 1
    torque_limit: float = math.inf  # [N m]
    base_error: float = 0.0  # std of each base coordinate error [m]
    length_error: float = 0.0  # std of each link length error [m]
    offset_error: float = 0.0  # std of each encoder zero offset [rad]
    encoder_noise: float = 0.0  # std of white Gaussian noise on each encoder reading [rad]
    #: :class:`rapm.faults.Fault` records injected into the plant (docs/faults.md).
    faults: tuple = ()
    #: ``"off"`` or a :data:`rapm.faults.MODES` mode of the fault-tolerant wrapper.
    fault_tolerance: str = "off"
    #: :class:`rapm.faults.Thresholds` of the detectors (None: the measured defaults).
    fault_thresholds: object = None

    def __post_init__(self):
        for f in (
            "parameter_error",
            "friction_error",
            "stribeck_velocity",
            "encoder_resolution",
            "base_error",
            "length_error",
            "offset_error",
            "encoder_noise",
        ):
            v = getattr(self, f)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ParameterError(f"scenario.{f}", v, "must be a finite number >= 0")
        if not (self.stribeck_ratio >= 1 and math.isfinite(self.stribeck_ratio)):
            raise ParameterError(
                "scenario.stribeck_ratio", self.stribeck_ratio, "must be a finite number >= 1"
            )
        if self.delay_samples not in (0, 1):
            raise ParameterError("scenario.delay_samples", self.delay_samples, "must be 0 or 1")
        if not self.torque_limit > 0:
            raise ParameterError("scenario.torque_limit", self.torque_limit, "must be > 0 [N m]")
        if self.fault_thresholds is not None and not isinstance(self.fault_thresholds, Thresholds):
            raise ParameterError(
                "scenario.fault_thresholds", self.fault_thresholds, "must be a Thresholds or None"
            )

        if not isinstance(self.faults, tuple) or not all(isinstance(f, Fault) for f in self.faults):
            raise ParameterError("scenario.faults", self.faults, "must be a tuple of Fault records")
        if self.fault_tolerance not in ("off", *MODES):
            raise ParameterError(
                "scenario.fault_tolerance",
                self.fault_tolerance,
                f"must be one of {('off', *MODES)}",
            )

    def settings(self) -> dict:
        d = asdict(self)
        d["torque_limit"] = None if math.isinf(self.torque_limit) else self.torque_limit
        d["faults"] = [f.settings() for f in self.faults]
        th = self.fault_thresholds
        d["fault_thresholds"] = None if th is None else th.settings()
        return d

    def active_parts(self) -> list[str]:
        ideal = Scenario()
        parts = [
            p for p in PARTS if any(getattr(self, f) != getattr(ideal, f) for f in _PART_FIELDS[p])
        ]
        noise = ["noise"] if self.encoder_noise > 0 else []
        return parts + noise + (["faults"] if self.faults else [])

    # ----------------------------------------------------------------- draws
    def true_parameters(self, nominal: MechanismParameters, seed: int) -> MechanismParameters:
        """The plant's true mechanism: the nominal one with this scenario's errors drawn
        from ``seed``."""
        # spawn(4)'s first three children are spawn(3)'s: adding the offset stream
        # changed no earlier draw
        s_par, s_fric, s_cal, s_off = (
            np.random.default_rng(c) for c in np.random.SeedSequence(seed).spawn(4)
        )
        chains = []
        p = self.parameter_error
        for c in nominal.chains:
            zp = s_par.standard_normal(7)
            zf = s_fric.standard_normal(2)
            zc = s_cal.standard_normal(4)
            zo = s_off.standard_normal()
            l1 = c.active_length + self.length_error * zc[2]
            l2 = c.passive_length + self.length_error * zc[3]
            fe = self.friction_error
            fc = c.coulomb_friction * clip_factor(1 + fe * zf[0])
            chains.append(
                c.replace(
                    base=(c.base[0] + self.base_error * zc[0], c.base[1] + self.base_error * zc[1]),
                    active_length=l1,
                    passive_length=l2,
                    **rr_link_draws(c, p, zp, l1, l2),
                    coulomb_friction=fc,
                    viscous_friction=c.viscous_friction
                    * clip_factor(1 + self.friction_error * zf[1]),
                    static_friction=fc * self.stribeck_ratio,
                    stribeck_velocity=self.stribeck_velocity,
                    encoder_offset=c.encoder_offset + self.offset_error * zo,
                )
            )
        me = nominal.end_effector_mass * clip_factor(
            1 + self.parameter_error * s_par.standard_normal()
        )
        return nominal.replace(
            chains=tuple(chains),
            end_effector_mass=me,
            name=f"{nominal.name} (true plant, scenario {self.name}, seed {seed})",
        )

    def true_mechanism(self, nominal: Mechanism, seed: int) -> Mechanism:
        if getattr(nominal, "task", "point") == "platform":
            return self._platform_true(nominal, seed)
        return Mechanism(self.true_parameters(nominal.params, seed))

    def _platform_true(self, nominal, seed: int):
        """A platform's true machine: the mismatch drawn on its parameters
        (:func:`.platform_scenario.platform_true_parameters`); the nominal machine itself
        when the scenario has none."""
        ideal = Scenario()
        fields = (*_PART_FIELDS["parameters"], *_PART_FIELDS["friction"])
        fields += _PART_FIELDS["calibration"]
        if not any(getattr(self, f) != getattr(ideal, f) for f in fields):
            return nominal
        return PlatformMechanism(platform_true_parameters(self, nominal.params, seed))

    def wrap_plant(self, plant, seed: int = 0):
        """The plant as the controller sees it: actuator faults on the machine, encoder
        noise (``encoder_noise``, its stream drawn from ``seed``, the run's), encoder
        quantization, then encoder faults (:mod:`rapm.simulation.plant_faults`)."""
        plant = apply_actuator_faults(plant, self.faults)
        if self.encoder_noise > 0:
            plant = apply_encoder_faults(plant, self.noise_faults(plant.n, seed))
        if self.encoder_resolution > 0:
            plant = QuantizedEncoders(plant, self.encoder_resolution)
        return apply_encoder_faults(plant, self.faults)

    def noise_faults(self, n: int, seed: int) -> tuple:
        """The ``encoder_noise`` of this scenario as fault records on chains ``1..n``,
        active from t = 0 for the whole run, their streams drawn from ``seed``
        (:class:`rapm.simulation.plant_faults.EncoderNoise`); empty without noise."""
        if self.encoder_noise <= 0:
            return ()
        return tuple(
            Fault("encoder_noise", chain=i, start=0.0, magnitude=self.encoder_noise, seed=seed)
            for i in range(1, n + 1)
        )

    def wrap_controller(self, controller):
        """The controller as the drives see it: the fault-tolerant wrapper (if
        ``fault_tolerance`` is not ``"off"``), delay, then saturation."""
        if self.fault_tolerance != "off":
            controller = FaultTolerant(
                controller,
                mode=self.fault_tolerance,
                thresholds=self.fault_thresholds,
                delay_samples=self.delay_samples,
                torque_limit=self.torque_limit,
            )
        if self.delay_samples == 1:
            controller = OneSampleDelay(controller)
        if math.isfinite(self.torque_limit):
            controller = TorqueSaturation(controller, self.torque_limit)
        return controller


IDEAL = Scenario()
REALISTIC = Scenario(
    name="realistic",
    parameter_error=0.10,
    friction_error=0.20,
    stribeck_ratio=1.3,
    stribeck_velocity=0.02,
    encoder_resolution=2 * math.pi / 2**17,
    delay_samples=1,
    torque_limit=60.0,
    base_error=0.3e-3,
    length_error=0.2e-3,
    offset_error=0.5e-3,
)


#: The named scenarios of the benchmark protocol besides ``ideal`` and ``realistic``
#: (see the module docstring; every value an estimate, docs/scenarios.md).
NAMED = {
    "friction-mismatch": replace(
        IDEAL,
        name="friction-mismatch",
        **{f: getattr(REALISTIC, f) for f in _PART_FIELDS["friction"]},
    ),
    "sensor-noise": replace(IDEAL, name="sensor-noise", encoder_noise=1.0e-4),
}


def only(part: str) -> Scenario:
    """The ideal plant with one realistic effect switched on (for ablations)."""
    if part not in PARTS:
        raise ParameterError("scenario part", part, f"must be one of {PARTS}")
    return replace(IDEAL, name=part, **{f: getattr(REALISTIC, f) for f in _PART_FIELDS[part]})


def from_spec(spec: str) -> Scenario:
    """``"ideal"``, ``"realistic"``, a :data:`NAMED` scenario (``"friction-mismatch"``,
    ``"sensor-noise"``), ``"realistic-PART"`` (all but one effect) or a comma-separated
    list of parts (``"friction,delay"``)."""
    if not isinstance(spec, str) or not spec:
        raise ParameterError("scenario", spec, "must be a non-empty string")
    if spec == "ideal":
        return IDEAL
    if spec == "realistic":
        return REALISTIC
    if spec in NAMED:
        return NAMED[spec]
    if spec.startswith("realistic-"):
        part = spec[len("realistic-") :]
        if part not in PARTS:
            raise ParameterError("scenario", spec, f"'realistic-PART' needs PART in {PARTS}")
        return replace(REALISTIC, name=spec, **{f: getattr(IDEAL, f) for f in _PART_FIELDS[part]})
    parts = [p.strip() for p in spec.split(",")]
    bad = [p for p in parts if p not in PARTS]
    if bad:
        raise ParameterError(
            "scenario",
            spec,
            f"unknown part {bad[0]!r}: use 'ideal', 'realistic', "
            f"{', '.join(repr(k) for k in NAMED)}, "
            f"'realistic-PART' or a comma list of {PARTS}",
        )
    fields = {}
    for p in parts:
        fields.update({f: getattr(REALISTIC, f) for f in _PART_FIELDS[p]})
    return replace(IDEAL, name=spec, **fields)
