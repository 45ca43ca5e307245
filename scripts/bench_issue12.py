"""Issue-12 benchmark: this tree against a baseline commit, side by side in one run.

    python scripts/bench_issue12.py [--baseline a5e7586] [--rounds 2] [--json FILE]

Every figure of issue 12's target table, measured on both trees in alternating fresh
subprocesses (same machine, same moment; each tree at *its own default* integrator,
which is what "default accuracy" means for a user of that tree):

* ``controller_step_us`` -- one coordination-controller step from Python
  (``rapm.studies.bench.controller_step_us``), and ``paper_run_ms`` (the paper run
  end to end, ``bench.paper_run``), single thread (``NUMBA_NUM_THREADS=1``), CPU and
  wall medians of ``--rounds`` processes;
* ``batch_runs_per_s``, ``batch_cpu_ms_per_run``, ``batch_peak_memory_mb`` -- the
  1000-run realistic batch on 2 worker threads (``bench.batch``) in a fresh process,
  after a 20-run batch in another process has filled the kernel cache;
* ``mujoco_ratio_*`` -- the plain MuJoCo loop against rapm, one thread each
  (``bench.mujoco_comparison``);
* ``help_s`` -- ``rapm --help`` in a fresh process (median of 5), and ``first_run_s``
  -- the first paper run of a fresh process with an empty kernel cache.

Prints a Markdown table (baseline, this tree, ratio, target) and writes the raw figures
with the machine and versions to ``--json``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

sys.path.insert(0, str(ROOT / "src"))
from rapm.studies.bench import TARGETS, machine, versions  # noqa: E402  (issue 12's)

STEP_AND_RUN = """
import json, time
try:
    from rapm.studies import bench
except ImportError:  # a tree from before the studies/ room
    from rapm.experiments import bench
step = bench.controller_step_us(21, 2000)
paper = bench.paper_run(11)
print(json.dumps({"controller_step_us": step, **{k: v for k, v in paper.items()
                  if not isinstance(v, bool)}}))
"""

BATCH = """
import json
try:
    from rapm.studies import bench
except ImportError:  # a tree from before the studies/ room
    from rapm.experiments import bench
out, _ = bench.batch(1000)
print(json.dumps(out))
"""

BATCH_WARM = """
import json
try:
    from rapm.studies import bench
except ImportError:  # a tree from before the studies/ room
    from rapm.experiments import bench
out, _ = bench.batch(20)
print(json.dumps(out))
"""

MUJOCO = """
import json
try:
    from rapm.studies import bench
except ImportError:  # a tree from before the studies/ room
    from rapm.experiments import bench
out = bench.mujoco_comparison(False)
print(json.dumps({k: v for k, v in out.items() if k != "mujoco_comparison"}
                 | {"detail": out["mujoco_comparison"]}, default=str))
"""

FIRST_RUN = """
import time; t = time.perf_counter()
try:
    from rapm.studies.bench import paper_experiment
except ImportError:  # a tree from before the studies/ room
    from rapm.experiments.bench import paper_experiment
from rapm.experiments.run import run
run(paper_experiment())
print(time.perf_counter() - t)
"""


def _env(src: Path, **extra) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src), **extra}
    env.pop("NUMBA_CACHE_DIR", None)
    return env


def _json_of(src: Path, code: str, **extra) -> dict:
    p = subprocess.run(
        [sys.executable, "-c", code],
        env=_env(src, **extra),
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(p.stdout.strip().splitlines()[-1])


def _help_s(src: Path) -> float:
    code = "import sys; from rapm.cli.main import main; sys.exit(main())"
    walls = []
    for _ in range(5):
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-c", code, "--help"],
            env=_env(src),
            capture_output=True,
            check=True,
        )
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls)


def _first_run_s(src: Path) -> float:
    with tempfile.TemporaryDirectory() as cache:
        env = _env(src)
        env["NUMBA_CACHE_DIR"] = cache
        p = subprocess.run(
            [sys.executable, "-c", FIRST_RUN], env=env, capture_output=True, text=True, check=True
        )
    return float(p.stdout.strip().splitlines()[-1])


def _checkout(rev: str, into: Path) -> Path:
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", rev, "src"], capture_output=True, check=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into / "src"


def measure(trees: dict, rounds: int, log) -> dict:
    out = {name: {} for name in trees}
    single = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    for r in range(rounds):
        order = list(trees) if r % 2 == 0 else list(reversed(trees))
        for name in order:
            log(f"round {r + 1}: {name}: controller step and paper run")
            for k, v in _json_of(trees[name], STEP_AND_RUN, **single).items():
                out[name].setdefault(k, []).append(v)
    for name in trees:
        out[name] = {k: statistics.median(v) for k, v in out[name].items()}
    for name in trees:
        log(f"{name}: batch of 1000 runs")
        # a first batch process fills the kernel cache, so that the measured one loads
        # its kernels instead of compiling them (LLVM's peak memory is in ru_maxrss)
        _json_of(trees[name], BATCH_WARM)
        out[name].update(_json_of(trees[name], BATCH))
        log(f"{name}: plain MuJoCo loop against rapm")
        out[name].update(_json_of(trees[name], MUJOCO, **single))
        log(f"{name}: start-up")
        out[name]["help_s"] = _help_s(trees[name])
        out[name]["first_run_s"] = _first_run_s(trees[name])
    return out


def _fmt(v, unit: str) -> str:
    return "n/a" if v is None else f"{v:.3g} {unit}"


def table(res: dict, base: str) -> str:
    """The figures side by side; "better" is how many times better this tree is
    (baseline / this tree for times, this tree / baseline for rates and ratios)."""
    rows = [
        ("paper_run_ms", "paper run, single thread, each tree's default accuracy", "ms"),
        ("paper_run_setup_ms", "  of which setup (build)", "ms"),
        ("paper_run_loop_ms", "  of which the compiled loop", "ms"),
        ("batch_runs_per_s", "1000 realistic runs, 2 worker threads", "runs/s"),
        ("batch_cpu_ms_per_run", "  CPU time per batch run", "ms"),
        ("mujoco_ratio_matched_accuracy", "plain MuJoCo loop / rapm, matched accuracy", "×"),
        ("mujoco_ratio_same_integrator", "plain MuJoCo loop / rapm, RK4 at 0.2 ms both", "×"),
        ("controller_step_us", "coordination-controller step from Python", "µs"),
        ("help_s", "`rapm --help`", "s"),
        ("first_run_s", "first paper run, empty kernel cache (compilation)", "s"),
        ("batch_peak_memory_mb", "peak RSS, 1000-run batch process", "MB"),
    ]
    a, b = res["trees"][base], res["trees"]["this tree"]
    lines = [
        f"| figure | what | {base} | this tree | better | target |",
        "|---|---|---:|---:|---:|---|",
    ]
    for key, what, unit in rows:
        va, vb = a.get(key), b.get(key)
        t = TARGETS.get(key)
        higher_better = key.startswith(("batch_runs", "mujoco_ratio"))
        ratio = ""
        if va and vb:
            ratio = f"{(vb / va if higher_better else va / vb):.2f}×"
        lines.append(
            f"| `{key}` | {what} | {_fmt(va, unit)} | {_fmt(vb, unit)} | {ratio} | "
            f"{f'{t[0]} {t[1]:g}' if t else ''} |"
        )
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="a5e7586")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()

    def log(s):
        print(f"bench_issue12: {s}", file=sys.stderr, flush=True)

    with tempfile.TemporaryDirectory() as tmp:
        base_src = _checkout(args.baseline, Path(tmp))
        trees = {args.baseline: base_src, "this tree": ROOT / "src"}
        t0 = time.perf_counter()
        res = {"trees": measure(trees, args.rounds, log)}
    res["seconds"] = time.perf_counter() - t0
    res.update(machine=machine(), versions=versions(), baseline=args.baseline)
    print(table(res, args.baseline))
    if args.json:
        tmp = args.json.with_suffix(args.json.suffix + ".tmp")
        tmp.write_text(json.dumps(res, indent=1, default=str))
        tmp.replace(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
