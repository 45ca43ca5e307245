"""Compile the built-in kernels a first paper result needs, into the on-disk cache:
``python -m rapm._warm`` (``make run``'s set-up runs it after installing).

It runs the paper's experiment briefly (0.02 s) for each of ``rapm reproduce``'s
controllers (APD, coordination with ``S^T`` and with ``S^+``) on the ideal and the
realistic scenario, rigid plant, default integrator: the same specialisations (law x
plant) as the full runs, so a user's first ``rapm reproduce`` or ``rapm simulate`` of
those laws loads them from the cache (:mod:`rapm._cache`) instead of compiling. It
writes nothing but that cache; a user's own law still compiles on its first use.
"""

from __future__ import annotations

import sys
import time

#: Seconds of the paper run used to compile (a few samples: compiling is per kernel,
#: not per sample).
WARM_DURATION = 0.02


def warm(log=None) -> float:
    """Run the warm-up runs; returns their wall time [s]."""
    from .experiments.run import Experiment, run
    from .mechanism import load_mechanism
    from .simulation.scenario import IDEAL, REALISTIC
    from .studies.reproduce import PAPER_CONTROLLERS
    from .trajectories import paper_circle

    t0 = time.perf_counter()
    model = load_mechanism("shang2009")
    for scenario in (IDEAL, REALISTIC):
        for name, (kind, opts) in PAPER_CONTROLLERS.items():
            exp = Experiment(
                trajectory=paper_circle(),
                controller=kind,
                controller_options=dict(opts),
                scenario=scenario,
                duration=WARM_DURATION,
            )
            run(exp, model)
            if log:
                log(f"warmed {name} ({'ideal' if scenario is IDEAL else 'realistic'})")
    return time.perf_counter() - t0


def main() -> int:
    seconds = warm()
    print(f"rapm: built-in kernels compiled and cached ({seconds:.1f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
