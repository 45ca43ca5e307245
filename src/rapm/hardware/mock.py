"""A mock robot: the :class:`~rapm.hardware.robot.Robot` interface over a simulated
plant in this process, no socket, no second process -- for testing an adapter's
caller, a law on the real-time path, or ``rapm run`` itself without motors:

    rapm run examples/paper_coordination_pinv.toml --robot rapm.hardware.mock:MockRobot

or from Python ``run_on_robot(MockRobot(period=0.002), law, model, trajectory, 0.002)``.

It keeps time as a drive does: tick ``j`` is due at ``t0 + j T_s`` from
:meth:`MockRobot.connect` (``perf_counter_ns``); :meth:`MockRobot.read` waits for the
next tick, advances the plant to it under the torque held since the last one (a
command acts from the tick after it arrives: a one-sample computation delay, as the
``realistic`` scenario's), samples the encoders and returns the reading stamped with the
tick's time. Ticks the caller was too late to read are still simulated (the plant
stays in real time) and counted as ``skipped``. A command later than
``command_timeout`` faults it (COMMAND_TIMEOUT), as a drive's watchdog; non-finite
torques fault it (BAD_COMMAND); torques are clipped to ``torque_limit``.

Exclusive ownership is kept per object: a second :meth:`connect` before
:meth:`close` raises :class:`~rapm.hardware.robot.RobotError`.
"""

from __future__ import annotations

import math

import numpy as np

from . import protocol as P
from .realtime import now_ns, wait_until
from .robot import Reading, RobotError, RobotInfo


class MockRobot:
    """``MockRobot(period=0.002, mechanism="shang2009", at=(0.29, 0.29))``: the rigid
    plant of ``mechanism`` (a preset name or file, or a Mechanism) at rest at ``at``
    [m]; ``plant``: any plant of the plant protocol instead (reset to ``at``)."""

    def __init__(
        self,
        period: float = 0.002,
        mechanism="shang2009",
        at=(0.29, 0.29),
        plant=None,
        torque_limit: float = math.inf,
        command_timeout: float = 0.01,
        name: str = "mock",
    ):
        from ..errors import ParameterError

        if not (isinstance(period, float | int) and 1e-4 <= period <= 0.1):
            raise ParameterError("period", period, "must be in [0.0001, 0.1] [s]")
        if not command_timeout > 0 or not math.isfinite(command_timeout):
            raise ParameterError("command_timeout", command_timeout, "must be a time > 0 [s]")
        if not torque_limit > 0:
            raise ParameterError("torque_limit", torque_limit, "must be > 0 [N m] (inf: none)")
        if plant is None:
            from ..mechanism import BaseMechanism, load_mechanism
            from ..simulation.rigid import RigidPlant

            model = (
                mechanism
                if isinstance(mechanism, BaseMechanism)
                else load_mechanism(mechanism, task="any")  # a point machine or a platform
            )
            plant = RigidPlant(model)
        self.plant = plant
        self.n = plant.n
        self.at = np.asarray(at, dtype=float)
        self.Ts_ns = P.period_ns(period)
        self.period = self.Ts_ns * 1e-9
        self.torque_limit = float(torque_limit)
        self.command_timeout = float(command_timeout)
        self.name = name
        self._owned = False
        self.counts = {"ticks": 0, "skipped": 0, "commands": 0}
        plant.reset(self.at, np.zeros(len(self.at)))
        plant.advance(np.zeros(self.n), self.period)  # compiled before the first tick
        plant.measure()
        plant.reset(self.at, np.zeros(len(self.at)))

    # ------------------------------------------------------------- the Robot interface
    def connect(self) -> RobotInfo:
        if self._owned:
            raise RobotError("the mock robot is owned by another runner")
        self._owned = True
        self.plant.reset(self.at, np.zeros(len(self.at)))
        self.mode, self.fault = P.DISABLED, P.NO_FAULT
        self.tau = np.zeros(self.n)
        self._next_tau = None
        self._t0 = now_ns()
        self._j = 0  # the next tick to publish
        self._last_cmd_ns = self._t0
        self._latency = -1
        return RobotInfo(n=self.n, period=self.period, torque_limit=(self.torque_limit,) * self.n,
                         command_timeout=self.command_timeout, name=self.name)  # fmt: skip

    def _tick(self, j: int) -> Reading:
        """Advance to tick ``j`` (from ``j - 1``) and sample it."""
        if j > 0:
            self.plant.advance(self.tau if self.mode == P.ENABLED else np.zeros(self.n),
                               self.period)  # fmt: skip
        due = self._t0 + j * self.Ts_ns
        if self._next_tau is not None:  # a command acts from the tick after its arrival
            self.tau, self._next_tau = self._next_tau, None
        if self.mode == P.ENABLED and due - self._last_cmd_ns > self.command_timeout * 1e9:
            self._fault(P.COMMAND_TIMEOUT)
        qe, dqe = self.plant.state()
        self.counts["ticks"] += 1
        return Reading(seq=j + 1, t_robot=due * 1e-9, qa=np.array(self.plant.measure(), float),
                       mode=self.mode, fault=self.fault, applied_seq=0,
                       cmd_latency=self._latency * 1e-9 if self._latency >= 0 else math.nan,
                       received_ns=max(due, now_ns()), t_ns=due, qe=np.array(qe),
                       dqe=np.array(dqe))  # fmt: skip

    def read(self, until_ns: int) -> Reading | None:
        due = self._t0 + self._j * self.Ts_ns
        if due > until_ns:
            wait_until(until_ns, 0)
            return None
        wait_until(due, 100_000)
        last = now_ns()
        newest = None
        while self._t0 + self._j * self.Ts_ns <= last:  # every elapsed tick is simulated
            if newest is not None:
                self.counts["skipped"] += 1
            newest = self._tick(self._j)
            self._j += 1
        return newest

    def write(self, tau, state_seq: int) -> None:
        tau = np.asarray(tau, dtype=float)
        if self.mode != P.ENABLED:
            return
        if tau.shape != (self.n,) or not np.all(np.isfinite(tau)):
            self._fault(P.BAD_COMMAND)
            return
        now = now_ns()
        self._next_tau = np.clip(tau, -self.torque_limit, self.torque_limit)
        self._last_cmd_ns = now
        self._latency = now - (self._t0 + (state_seq - 1) * self.Ts_ns)
        self.counts["commands"] += 1

    def enable(self, timeout: float) -> Reading:
        if self.mode == P.FAULT:
            raise RobotError(f"robot reports a fault: {P.FAULT_NAMES[self.fault]}")
        self.mode, self.tau, self._next_tau = P.ENABLED, np.zeros(self.n), None
        self._last_cmd_ns = now_ns()
        r = self.read(now_ns() + int(timeout * 1e9))
        if r is None or r.mode != P.ENABLED:
            raise RobotError(f"robot did not confirm ENABLE within {timeout:g} s")
        return r

    def disable(self, timeout: float) -> Reading | None:
        self.tau, self._next_tau = np.zeros(self.n), None
        if self.mode == P.ENABLED:
            self.mode = P.DISABLED
        return self.read(now_ns() + int(timeout * 1e9))

    def ping(self) -> None:
        pass

    def close(self) -> None:
        self.tau, self._next_tau = np.zeros(self.n), None
        if getattr(self, "mode", P.DISABLED) == P.ENABLED:
            self.mode = P.DISABLED
        self._owned = False

    def _fault(self, code: int) -> None:
        self.mode, self.fault = P.FAULT, code
        self.tau, self._next_tau = np.zeros(self.n), None
