"""Iterative learning over repeated trials of one experiment (:mod:`rapm.control.ilc`).

:func:`learn` runs the experiment's path ``trials`` times on the same plant draw (the
scenario's true machine for the experiment's seed: the repeatable part of the error is
what learning removes), the :class:`~rapm.control.ilc.ILC` wrapper learning a joint-torque
feed-forward between trials, and returns the learning curve: per trial the RMS and max
joint error ``e_a = qa_d - qa`` (the encoders: what the controller sees) [rad], its part
in ``range(S)`` (what a motion can remove; the rest is the inconsistency of
miscalibrated encoders, which no torque changes) [rad], and the true task error [m].
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import ParameterError

#: The learning has converged when the last trial's RMS joint error changed by less
#: than this fraction of the previous trial's (and the run was stable).
CONVERGED_CHANGE = 0.02


@dataclass
class LearningResult:
    """The learning curve of :func:`learn` (one entry per trial, trial 1 first)."""

    rms_joint_error_rad: list  # RMS over joints and samples of e_a
    max_joint_error_rad: list
    rms_range_error_rad: list  # RMS of the projection of e_a on range(S(qe_d))
    rms_task_error_m: list  # true task error
    max_task_error_m: list
    peak_torque_Nm: list
    stable: list
    feedforward: np.ndarray  # (K, n) [N m] learned after the last trial, K samples run
    sample_time: float
    converged: bool
    settings: dict = field(default_factory=dict)
    runs: list = field(default_factory=list)  # the RunResults kept (first and last)

    def rows(self) -> list[dict]:
        """One record per trial (the learning-curve table)."""
        return [
            {
                "trial": j + 1,
                "rms_joint_error_rad": self.rms_joint_error_rad[j],
                "max_joint_error_rad": self.max_joint_error_rad[j],
                "rms_range_error_rad": self.rms_range_error_rad[j],
                "rms_task_error_m": self.rms_task_error_m[j],
                "max_task_error_m": self.max_task_error_m[j],
                "peak_torque_Nm": self.peak_torque_Nm[j],
                "stable": self.stable[j],
            }
            for j in range(len(self.stable))
        ]


def ilc_experiment(exp, **ilc_options):
    """``exp`` with its controller wrapped by ILC (unchanged if it is ILC already; then
    ``ilc_options`` update its options)."""
    if exp.controller == "ilc":
        return replace(exp, controller_options={**exp.controller_options, **ilc_options})
    opts = {"law": exp.controller, "law_options": dict(exp.controller_options), **ilc_options}
    return replace(exp, controller="ilc", controller_options=opts)


def learn(exp, trials: int, progress=None, **ilc_options) -> LearningResult:
    """Run ``exp`` (its law wrapped by ILC, :func:`ilc_experiment`) for ``trials``
    trials, learning between them; ``progress(1)`` after each trial."""
    from ..experiments.run import build, finish, simulate_built
    from ..simulation.loop import unwrap_controller

    if isinstance(trials, bool) or not isinstance(trials, int) or not 1 <= trials <= 1000:
        raise ParameterError("--trials", trials, "must be an integer in [1, 1000]")
    exp = ilc_experiment(exp, **ilc_options)
    nominal, plant, ctl = build(exp)
    ilc = unwrap_controller(ctl)[0]
    out = LearningResult([], [], [], [], [], [], [], np.zeros(0), exp.sample_time, False)
    for j in range(trials):
        r = finish(exp, simulate_built(exp, nominal, plant, ctl))
        ea = r.e_a
        proj = ilc._proj if ilc._proj is not None else _projectors(ilc, len(ea))
        K = min(len(ea), len(proj))
        pe = np.einsum("kij,kj->ki", proj[:K], ea[:K])
        et = np.linalg.norm(r.e_task, axis=1)
        out.rms_joint_error_rad.append(float(np.sqrt(np.mean(ea**2))))
        out.max_joint_error_rad.append(float(np.max(np.abs(ea))))
        out.rms_range_error_rad.append(float(np.sqrt(np.mean(pe**2))))
        out.rms_task_error_m.append(float(np.sqrt(np.mean(et**2))))
        out.max_task_error_m.append(float(np.max(et)))
        out.peak_torque_Nm.append(float(np.max(np.abs(r.tau))))
        out.stable.append(bool(r.stable))
        if j == 0 or j == trials - 1:
            out.runs.append(r)
        ilc.end_trial()
        if progress is not None:
            progress(1)
    out.feedforward = ilc.feedforward[: len(out.runs[-1].t)]  # the samples a trial runs
    rms = out.rms_joint_error_rad
    out.converged = bool(
        trials >= 2
        and all(out.stable)
        and abs(rms[-1] - rms[-2]) <= CONVERGED_CHANGE * rms[-2]
        and rms[-1] <= rms[0]
    )
    out.settings = {"experiment": exp.settings(), "trials": trials}
    return out


def _projectors(ilc, steps):
    from ..control.ilc import range_projectors

    return range_projectors(ilc.model, ilc.trajectory, ilc.sample_time, steps)


def learning_table(res: LearningResult) -> str:
    """The learning curve as a Markdown table."""
    lines = [
        "| trial | RMS e_a [mrad] | max e_a [mrad] | RMS e_a in range(S) [mrad] | "
        "RMS task error [mm] | peak torque [N m] | stable |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in res.rows():
        lines.append(
            f"| {row['trial']} | {row['rms_joint_error_rad'] * 1e3:.4f} | "
            f"{row['max_joint_error_rad'] * 1e3:.4f} | {row['rms_range_error_rad'] * 1e3:.4f} | "
            f"{row['rms_task_error_m'] * 1e3:.4f} | {row['peak_torque_Nm']:.2f} | "
            f"{'yes' if row['stable'] else 'NO'} |"
        )
    return "\n".join(lines)
