#!/usr/bin/python3
"""Draws the paper's Fig. 3 for one or more training runs: normalized Q-value, normalized reward and
final hand error per episode (moving averages), plus evaluation success over env steps.

usage: tools/plot_training.py RUN_DIR [RUN_DIR ...] --out fig3.png [--raw-q]
--raw-q draws the critic's mean Q itself over env steps (symmetric log scale) instead of Fig. 3's
normalized curve, whose min-max scaling hides the sign: every reward here is negative but the
reaching bonus, so a positive Q is a diverging critic (docs/research/17_paper_preset_diagnosis.md and 18_paper_divergence_bisected.md, findings 13 and 14).
Needs Debian's python3-matplotlib (installed by scripts/setup.sh); run with /usr/bin/python3.
"""
import argparse
import csv
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read_csv(path):
    # A run killed mid-write can leave its last line cut short; such rows are dropped.
    with open(path) as f:
        return [r for r in csv.DictReader(f) if None not in r.values() and "" not in r.values()]


def moving_average(xs, window):
    out, acc = [], 0.0
    for i, x in enumerate(xs):
        acc += x
        if i >= window:
            acc -= xs[i - window]
        out.append(acc / min(i + 1, window))
    return out


def normalize(xs):
    lo, hi = min(xs), max(xs)
    return [(x - lo) / (hi - lo) if hi > lo else 0.0 for x in xs]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--out", default="fig3.png")
    ap.add_argument("--window", type=int, default=100)
    ap.add_argument("--raw-q", action="store_true", help="mean Q over env steps, not normalized")
    args = ap.parse_args()
    fig, axes = plt.subplots(1, 4, figsize=(18, 4))
    for run in args.runs:
        label = os.path.basename(os.path.normpath(run))
        rows = read_csv(os.path.join(run, "episodes.csv"))
        if not rows:
            continue
        ep = [int(r["episode"]) for r in rows]
        q = moving_average([float(r["mean_q"]) for r in rows], args.window)
        ret = moving_average([float(r["return"]) for r in rows], args.window)
        err = moving_average([float(r["final_error"]) for r in rows], args.window)
        if args.raw_q:
            axes[0].plot([int(r["env_steps"]) for r in rows], q, label=label)
        else:
            axes[0].plot(ep, normalize(q), label=label)
        axes[1].plot(ep, normalize(ret), label=label)
        axes[2].plot(ep, err, label=label)
        evals_path = os.path.join(run, "evals.csv")
        if os.path.exists(evals_path):
            ev = read_csv(evals_path)
            steps = [int(r["env_steps"]) for r in ev]
            for tol in ("0.01", "0.02", "0.05"):
                axes[3].plot(steps, [100 * float(r["success_" + tol]) for r in ev], marker=".", label=f"{label} {tol} m")
    axes[0].set_title("(a) mean Q of replayed transitions" if args.raw_q else "(a) normalized Q-value")
    if args.raw_q:
        axes[0].set_yscale("symlog", linthresh=10)
    axes[1].set_title("(b) normalized reward")
    axes[2].set_title("(c) final hand error [m]")
    axes[3].set_title("evaluation success [%]")
    for a, xl in zip(axes, ("env steps" if args.raw_q else "episode", "episode", "episode", "env steps")):
        a.set_xlabel(xl)
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(args.out)


if __name__ == "__main__":
    main()
