"""``rapm bench``: the performance figures of issue #6 (see BENCHMARKS.md)."""

from __future__ import annotations

import json
import sys

from ._light import command_parser


def register(sub) -> None:
    p = command_parser(
        sub,
        "bench",
        description="Times one controller step, one model evaluation, one paper run (fast "
        "and Python loop), a batch of 1000 paper runs on all cores, the same run on the "
        "MuJoCo plant, and this machine's single-core peak; prints a table and, with "
        "--json, writes every figure with the machine and versions.",
    )
    p.add_argument(
        "--quick", action="store_true", help="few repeats and a 20-run batch (CI smoke test)"
    )
    p.add_argument("--json", metavar="FILE", help="also write the figures to FILE as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..results.writing import claim_output_file

    out = None if args.json is None else claim_output_file(args.json, "--json")
    from ..results.output import atomic_write_text, json_text
    from ..studies.bench import bench, table

    res = bench(quick=args.quick, log=lambda s: print(f"bench: {s}", file=sys.stderr))
    m = res["machine"]
    print(
        f"rapm bench{' --quick' if args.quick else ''}: {m['cpu']}, {m['nproc']} cores, "
        f"load {m['load_average_at_start']}"
    )
    print(table(res))
    split = res["per_sample_split_us"]
    print("per sample (compiled): " + ", ".join(f"{k} {v:.2f}" for k, v in split.items()))
    print(
        f"single core: matmul {res['matmul_gflops_1core']} GFLOP/s, scalar "
        f"{res['scalar_dependent_gflops_1core']:.2f} GFLOP/s"
    )
    if out is not None:
        # objects as strings, then NaN/inf as null (never NaN or Infinity in JSON)
        atomic_write_text(out, json_text(json.loads(json.dumps(res, default=str))))
        print(f"wrote {args.json}")
    return 0
