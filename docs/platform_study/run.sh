#!/bin/sh
# The 4-RRR platform study (docs/platform_study.md), exactly as committed: every law tuned
# by `rapm tune` under the same budget on the same plant draws, then the summary table.
# Run from the repository root: sh docs/platform_study/run.sh   (or RAPM="python -m rapm.cli.main" PYTHON=python)
set -e
RAPM=${RAPM:-rapm}
OUT=${OUT:-docs/platform_study}
for scenario in ideal realistic; do
  if [ "$scenario" = ideal ]; then DRAWS="--seeds 1 --heldout 1"; else DRAWS="--seeds 4 --heldout 10"; fi
  for traj in circle swing; do
    for law in apd coordination_pinv coordination_transpose; do
      case $law in apd) PARAMS=Kp,Kv ;; *) PARAMS=R,P,Kd ;; esac
      rm -rf "$OUT/${scenario}_${traj}/$law"
      $RAPM tune "$OUT/experiments/4rrr_${traj}_${law}.toml" --params $PARAMS \
        --scenario $scenario $DRAWS --trials 40 --budget 'peak_torque<=apd-paper' \
        --objective rms_e_a --workers 2 --out "$OUT/${scenario}_${traj}/$law" \
        || echo "rapm tune found no feasible candidate for $law ($scenario, $traj)"
    done
  done
done
${PYTHON:-python} docs/platform_study/summarise.py "$OUT"
