"""Where a first run's compilation goes (docs/performance.md, "Compilation and its cache").

    NUMBA_CACHE_DIR=$(mktemp -d) PYTHONPATH=src python scripts/compile_profile.py [bs3|rk4|...]

Run it with an empty ``NUMBA_CACHE_DIR`` (otherwise little or nothing compiles). One paper
run (``paper_experiment(0, integrator=...)``) in this process; numba's ``numba:compile``
events give each compiled function's time, *exclusive* of the functions compiled inside
it (its callees), and the ``numba:llvm_lock`` events the part spent in LLVM. Times are
process CPU time (``time.process_time``: less distorted than wall time on a shared
machine); the table is sorted by exclusive time.
"""

from __future__ import annotations

import collections
import sys
import time


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    integrator = argv[0] if argv else "bs3"
    c0, t0 = time.process_time(), time.perf_counter()
    from numba.core import event

    stack = []  # [name, cpu at start, cpu of callees]
    excl = collections.defaultdict(float)
    count = collections.Counter()
    llvm = collections.defaultdict(float)
    llvm_start = []

    def name_of(d):
        fn = getattr(d, "py_func", None)
        if fn is None:
            return str(d)
        return f"{fn.__module__}.{fn.__qualname__.split('__')[0]}"

    class Compiles(event.Listener):
        def on_start(self, ev):
            stack.append([name_of(ev.data["dispatcher"]), time.process_time(), 0.0])

        def on_end(self, ev):
            name, start, inner = stack.pop()
            dt = time.process_time() - start
            excl[name] += dt - inner
            count[name] += 1
            if stack:
                stack[-1][2] += dt

    class Llvm(event.Listener):
        def on_start(self, ev):
            llvm_start.append(time.process_time())

        def on_end(self, ev):
            dt = time.process_time() - llvm_start.pop()
            if not llvm_start and stack:
                llvm[stack[-1][0]] += dt

    event.register("numba:compile", Compiles())
    event.register("numba:llvm_lock", Llvm())

    from rapm.experiments.run import run
    from rapm.studies.bench import paper_experiment

    c1, t1 = time.process_time(), time.perf_counter()
    run(paper_experiment(0, integrator=integrator))
    c2, t2 = time.process_time(), time.perf_counter()
    total = sum(excl.values())
    print(
        f"import {t1 - t0:.2f} s wall ({c1 - c0:.2f} s CPU); first run {t2 - t1:.2f} s wall, "
        f"{c2 - c1:.2f} s CPU; compiling {total:.2f} s CPU, of which LLVM "
        f"{sum(llvm.values()):.2f} s"
    )
    print(f"{'CPU s':>7} {'share':>6} {'n':>3} {'LLVM s':>7}  function")
    for name, v in sorted(excl.items(), key=lambda kv: -kv[1]):
        share = 100 * v / total if total else 0.0
        print(f"{v:7.3f} {share:5.1f}% {count[name]:3d} {llvm.get(name, 0.0):7.3f}  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
