#!/usr/bin/env bash
# Scores every checkpoint a training run exported (policy_<steps>.bin, in step order: under
# <run>/learner/ for `poise train`, <run>/ for `poise learn`), raw and through the shield, on the
# same trials: one line per checkpoint with success at 1 / 2 / 5 cm and the fraction of trials
# that made an unsafe step. This is how the checkpoint tables under docs/results/ were made
# (e.g. docs/results/paper_td3/checkpoints_*.txt, docs/results/service_residual/*_selection*.txt).
#   tools/eval_checkpoints.sh [--poise BIN] [--seed S] [--trials N] RUN_DIR...
set -euo pipefail
poise=build/bin/poise
seed=20240
trials=300
while [[ $# -gt 0 && $1 == --* ]]; do
  case $1 in
    --poise) poise=$2; shift 2 ;;
    --seed) seed=$2; shift 2 ;;
    --trials) trials=$2; shift 2 ;;
    *) echo "eval_checkpoints: unknown flag $1" >&2; exit 2 ;;
  esac
done
[[ $# -ge 1 ]] || { echo "usage: $0 [--poise BIN] [--seed S] [--trials N] RUN_DIR..." >&2; exit 2; }

# "1 / 2 / 5 cm" percentages and the unsafe-trial percentage of one eval JSON.
summarise='import json,sys; r=json.load(sys.stdin); s=r["success_rate"]
print("%.1f / %.1f / %.1f unsafe %.1f%%" % tuple([100*s[k] for k in ("0.01","0.02","0.05")] + [100*r["unsafe_trial_fraction"]]))'

echo "# $trials trials, seed $seed; success at 1 / 2 / 5 cm (%), raw | shielded"
for run in "$@"; do
  dir=$run/learner
  [[ -d $dir ]] || dir=$run
  mapfile -t policies < <(ls "$dir"/policy_[0-9]*.bin 2>/dev/null | sort -V)
  [[ ${#policies[@]} -gt 0 ]] || { echo "eval_checkpoints: no policy_<steps>.bin under $dir" >&2; exit 1; }
  for p in "${policies[@]}"; do
    raw=$("$poise" eval --policy "$p" --trials "$trials" --seed "$seed" --json | /usr/bin/python3 -c "$summarise")
    shielded=$("$poise" eval --policy "$p" --trials "$trials" --seed "$seed" --shield --json | /usr/bin/python3 -c "$summarise")
    echo "$p raw $raw | shielded $shielded"
  done
done
