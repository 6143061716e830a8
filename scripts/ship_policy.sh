#!/usr/bin/env bash
# Ships a trained policy and its evidence, from finished run folders (after `poise learn`):
#   models/poise_fast_policy.bin        the checkpoint with the best 1 cm success on the training's
#                                       own evaluation trials (seed 20240)
#   models/poise_fast_policy.eval.json  its report on 300 held-out trials (seed 7)
#   docs/results/inprocess_extended_state/   Table I over the seeds, Fig. 3, each run's curves and config
# usage: scripts/ship_policy.sh RUN_DIR [MORE_SEED_RUN_DIRS ...] [-- PAPER_RUN_DIR ...]
set -euo pipefail
cd "$(dirname "$0")/.."
main_run=$1
runs=()
paper=()
target=runs
for a in "$@"; do
  if [ "$a" = "--" ]; then target=paper; continue; fi
  if [ $target = runs ]; then runs+=("$a"); else paper+=("$a"); fi
done
best=$(awk -F, 'NR > 1 && $4 >= best { best = $4; steps = $1 } END { print steps }' "$main_run/evals.csv")
[ -f "$main_run/policy_$best.bin" ] || { echo "no policy_$best.bin in $main_run" >&2; exit 1; }
echo "shipping $main_run/policy_$best.bin (best 1 cm success on the training evaluation)"
cp "$main_run/policy_$best.bin" models/poise_fast_policy.bin
./build/bin/poise eval --policy models/poise_fast_policy.bin --trials 300 --seed 7 --json --out models/poise_fast_policy.eval.json
out=docs/results/inprocess_extended_state
mkdir -p "$out"
table_args=()
for r in "${runs[@]}"; do table_args+=(--table "$r"); done
./build/bin/poise eval "${table_args[@]}" --trials 100 --seed 7 --out "$out/table1_fast.json" | tee "$out/table1_fast.txt"
for r in "${runs[@]}" "${paper[@]}"; do
  name=$(basename "$r")
  mkdir -p "$out/$name"
  cp "$r"/episodes.csv "$r"/evals.csv "$r"/config.txt "$out/$name/"
  [ -f "$r/summary.json" ] && cp "$r/summary.json" "$out/$name/"
done
/usr/bin/python3 tools/plot_training.py "${runs[@]}" "${paper[@]}" --out "$out/fig3.png"
