#!/usr/bin/env bash
# Measures every shipped robot with refinement only (--policy none): bench_ik per hand (200 goals),
# bench_ik_service (200 goals, one round) and the classical base on the 300 held-out trials
# (seed 7), each into OUT/<robot>_*.txt. Run on an otherwise idle machine: the figures are times.
# Usage: bench/measure_robots.sh OUT_DIR   (after a build into build/)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:?usage: bench/measure_robots.sh OUT_DIR}
mkdir -p "$OUT"
for cfg in models/poise_humanoid.yaml models/poppy_humanoid.yaml models/robots/robotis_op3/robotis_op3.yaml \
           models/robots/unitree_g1/unitree_g1.yaml; do
  r=$(basename "$cfg" .yaml)
  for h in right left; do build/bin/bench_ik --robot "$cfg" --hand "$h" --goals 200 --policy none > "$OUT/${r}_bench_ik_$h.txt" 2>&1; done
  timeout 300 build/bin/bench_ik_service --robot "$cfg" --goals 200 --rounds 1 --policy none > "$OUT/${r}_bench_ik_service.txt" 2>&1
  build/bin/poise eval --robot "$cfg" --baseline dls-guarded --baseline-limit-gain 0.75 --baseline-ramp-on sum --trials 300 \
    --seed 7 > "$OUT/${r}_base_eval.txt" 2>&1
done
echo "measured into $OUT"
