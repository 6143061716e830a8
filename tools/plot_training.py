#!/usr/bin/python3
"""Draws the paper's Fig. 3 for one or more training runs: normalized Q-value, normalized reward and
final hand error per episode (moving averages), plus evaluation success over env steps.

usage: tools/plot_training.py RUN_DIR [RUN_DIR ...] --out fig3.png [--raw-q]
A poise train run folder is read through its learner/ (its learner logs no episodes, so only the
evaluations are drawn). Runs whose evals.csv has the critic diagnostics get a second row of panels.
--raw-q draws the critic's mean Q itself over env steps (symmetric log scale) instead of Fig. 3's
normalized curve, whose min-max scaling hides the sign: every reward here is negative but the
reaching bonus, so a positive Q is a diverging critic (docs/research/17_paper_preset_diagnosis.md and 18_paper_divergence_bisected.md, findings 13 and 14).
Needs Debian's python3-matplotlib (installed by scripts/setup.sh); run with /usr/bin/python3.
"""
import argparse
import csv
import os
import sys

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


def run_folder(run):
    """The folder holding a run's CSVs: a `poise learn` run's own, or a `poise train` run's learner/."""
    learner = os.path.join(run, "learner")
    if not os.path.exists(os.path.join(run, "evals.csv")) and os.path.exists(os.path.join(learner, "evals.csv")):
        return learner
    return run


DIAGNOSTICS = ("q_mean", "q_p01", "q_p99", "critic_loss_median", "targets_out_of_range", "actions_near_bound")


def has_diagnostics(rows):
    return bool(rows) and all(k in rows[0] for k in DIAGNOSTICS)


def draw_diagnostics(axes, label, ev):
    """The critic diagnostics logged at every evaluation (learner/critic_diagnostics.h), one panel each:
    Q's mean with its 1st-99th percentile band, the median critic loss, the share of TD targets outside
    the feasible return range and the share of actions within 5% of the bound. A collapse shows in them
    before it shows in the success rate (docs/research/28_critic_stability.md)."""
    rows = [r for r in ev if r.get("q_mean") not in (None, "", "nan")]
    if not rows:
        return
    steps = [int(float(r["env_steps"])) for r in rows]
    f = lambda k: [float(r[k]) for r in rows]  # noqa: E731
    (line,) = axes[0].plot(steps, f("q_mean"), marker=".", label=label)
    axes[0].fill_between(steps, f("q_p01"), f("q_p99"), color=line.get_color(), alpha=0.15)
    axes[1].plot(steps, f("critic_loss_median"), marker=".", label=label)
    axes[2].plot(steps, [100 * x for x in f("targets_out_of_range")], marker=".", label=label)
    axes[3].plot(steps, [100 * x for x in f("actions_near_bound")], marker=".", label=label)


def main():
    ap = argparse.ArgumentParser(prog="tools/plot_training.py")
    ap.add_argument("runs", nargs="+", help="run folders (poise learn's, or poise train's: its learner/ is read)")
    ap.add_argument("--out", default="fig3.png")
    ap.add_argument("--window", type=int, default=100)
    ap.add_argument("--raw-q", action="store_true", help="mean Q over env steps, not normalized")
    args = ap.parse_args()
    runs = []
    for run in args.runs:
        folder = run_folder(run)
        if not os.path.exists(os.path.join(folder, "evals.csv")) and not os.path.exists(os.path.join(folder, "episodes.csv")):
            ap.error(f"{run}: no evals.csv or episodes.csv (not a run folder)")
        ev = read_csv(os.path.join(folder, "evals.csv")) if os.path.exists(os.path.join(folder, "evals.csv")) else []
        runs.append((os.path.basename(os.path.normpath(run)), folder, ev))
    with_diag = any(has_diagnostics(ev) for _, _, ev in runs)
    fig, grid = plt.subplots(2 if with_diag else 1, 4, figsize=(18, 8 if with_diag else 4), squeeze=False)
    axes = grid[0]
    for label, folder, ev in runs:
        episodes = os.path.join(folder, "episodes.csv")
        rows = read_csv(episodes) if os.path.exists(episodes) else []
        if not rows:
            # poise train's learner does not see episodes: no Fig. 3 curves, only the evaluations.
            print(f"{label}: no episodes.csv rows (a poise train run logs none): panels (a)-(c) left out", file=sys.stderr)
        else:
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
        if ev:
            steps = [int(float(r["env_steps"])) for r in ev]
            for tol in ("0.01", "0.02", "0.05"):
                axes[3].plot(steps, [100 * float(r["success_" + tol]) for r in ev], marker=".", label=f"{label} {tol} m")
        if with_diag and has_diagnostics(ev):
            draw_diagnostics(grid[1], label, ev)
    axes[0].set_title("(a) mean Q of replayed transitions" if args.raw_q else "(a) normalized Q-value")
    if args.raw_q:
        axes[0].set_yscale("symlog", linthresh=10)
    axes[1].set_title("(b) normalized reward")
    axes[2].set_title("(c) final hand error [m]")
    axes[3].set_title("evaluation success [%]")
    for a, xl in zip(axes, ("env steps" if args.raw_q else "episode", "episode", "episode", "env steps")):
        a.set_xlabel(xl)
    if with_diag:
        d = grid[1]
        d[0].set_title("(e) Q: mean, 1st-99th percentile")
        d[0].set_yscale("symlog", linthresh=10)
        d[1].set_title("(f) median critic loss")
        d[1].set_yscale("log")
        d[2].set_title("(g) TD targets outside the feasible range [%]")
        d[3].set_title("(h) actions within 5% of the bound [%]")
        for a in d:
            a.set_xlabel("env steps")
    for a in grid.flat:
        a.grid(alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(args.out)


if __name__ == "__main__":
    main()
