#!/usr/bin/python3
"""The paper's report in one command (`poise report`, or tools/report.py): regenerates DIR/paper.md
and its figures under DIR/paper/ from committed runs and shipped policies:

  (a) Table I beside the paper's own numbers, raw and shielded, for the presets (from the
      committed `poise eval --table` outputs under docs/results/);
  (b) Fig. 3 (normalized Q, reward and error per episode) for the runs that logged episodes
      (the curves of tools/plot_training.py, drawn here with one legend under the panels);
  (c) three reaching tasks in the spirit of the paper's Figs. 4-6 on the default robot: the hand
      path in 3D, the joint angles over time, the ZMP path inside the support polygon and its
      margin over time, for the paper networks' policy (raw and through the shield, `poise eval
      --goal`) and for the IK service (a real poise-ik-server behind `poise view`'s JSON API);
  (d) a screenshot of the web view (tests/view/view_browser_test.mjs, which also checks it).

Nothing is typed in by hand: every number and point comes from those files and answers.
usage: tools/report.py [--bin build/bin] [--out docs]
Needs Debian's python3-matplotlib (scripts/setup.sh); run with /usr/bin/python3.
"""
import argparse
import datetime
import importlib.util
import json
import os
import re
import subprocess
import sys
import urllib.request

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from mpl_toolkits.mplot3d import Axes3D  # noqa: E402,F401  (registers the 3d projection)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# Phaniteja et al., Table I: accuracy (%) over episodes, min / max / mean of their runs.
PAPER_TABLE1 = {
    "episodes": [900, 1200, 1500, 1800, 2100, 2700, 3000, 3900, 9900],
    "min": [23, 61, 72, 75, 79, 80, 76, 88, 87],
    "max": [36, 69, 78, 82, 85, 84, 83, 89, 93],
    "mean": [30, 66.33, 75, 78.33, 82.66, 82, 79.66, 88.66, 90],
}

# The presets' committed Table I runs (300 held-out trials, seed 7) and the seed folders whose
# evals.csv maps env steps to episodes. `doc` is where each run is described.
PRESETS = [
    {"name": "paper", "what": "the paper's DDPG as published",
     "raw": "docs/results/paper_long/table1.json", "shielded": None,
     "seeds": ["docs/results/paper_long/seed1", "docs/results/paper_long/seed2"],
     "doc": "research/23_paper_long.md"},
    {"name": "paper_td3", "what": "the paper's 400-300 CReLU networks with TD3's critic and hindsight",
     "raw": "docs/results/paper_td3/table1.json", "shielded": "docs/results/paper_td3/table1_shielded.json",
     "seeds": ["docs/results/paper_diagnosis/paper_learner_td3_fast_env_her_35min",
               "docs/results/paper_td3/seed2", "docs/results/paper_td3/seed3"],
     "doc": "research/22_paper_td3_shield.md"},
    {"name": "fast", "what": "the shipped residual recipe (small networks, a correction on the classical base)",
     "raw": "docs/results/residual_guarded_sum_clip/table1.json",
     "shielded": "docs/results/residual_guarded_sum_clip/table1_shielded.json",
     "seeds": [], "doc": "research/21_residual_long_shipped.md"},
    {"name": "paper_td3 + qnorm", "what": "`paper_td3` with the actor's -Q normalised (`learner.actor_q_normalize`), one seed to 500k",
     "raw": "docs/results/paper_td3/qnorm_seed1_500k/table1.json",
     "shielded": "docs/results/paper_td3/qnorm_seed1_500k/table1_shielded.json",
     "seeds": [], "doc": "research/27_holding_gains_long_runs.md"},
    {"name": "fast + qnorm", "what": "`fast` with the actor's -Q normalised, seed 2, 311k env steps",
     "raw": "docs/results/learning_vs_base/fast_qnorm_s2_50min/table1.json",
     "shielded": "docs/results/learning_vs_base/fast_qnorm_s2_50min/table1_shielded.json",
     "seeds": [], "doc": "research/27_holding_gains_long_runs.md"},
]

# Fig. 3: runs with per-episode logs (episodes.csv).
FIG3_RUNS = {
    "paper": PRESETS[0]["seeds"],
    "paper_td3": PRESETS[1]["seeds"],
}

# The three tasks (right hand, from the nominal pose; metres in W).
TASKS = [
    {"key": "front", "title": "a goal in front", "goal": [0.20, -0.10, 0.50]},
    {"key": "across", "title": "across the body, to the left side", "goal": [0.12, 0.12, 0.45]},
    {"key": "low", "title": "low and forward: the torso has to bend", "goal": [0.22, -0.10, 0.25]},
]
TASK_POLICY = "models/poise_paper_td3_policy.bin"
ROUTE_STYLE = {"policy, raw": ("#d62728", "-"), "policy, shielded": ("#ff7f0e", "--"), "IK service": ("#1f77b4", "-")}


def rel(path):
    return os.path.relpath(path, ROOT)


def load_json(path):
    with open(os.path.join(ROOT, path)) as f:
        return json.load(f)


def episodes_at(seed_dirs):
    """env steps -> mean episode count over the seeds whose evals.csv has that checkpoint."""
    by_steps = {}
    for d in seed_dirs:
        path = os.path.join(ROOT, d, "evals.csv")
        if not os.path.exists(path):
            continue
        with open(path) as f:
            header = f.readline().strip().split(",")
            for line in f:
                row = dict(zip(header, line.strip().split(",")))
                if len(row) != len(header) or int(row["episodes"]) < 0:
                    continue
                steps = (int(row["env_steps"]) + 500) // 1000 * 1000
                by_steps.setdefault(steps, []).append(int(row["episodes"]))
    return {s: sum(v) / len(v) for s, v in by_steps.items()}


# ---- (a) Table I ----
# One colour per preset; raw and shielded differ in line, marker and fill, so that curves a few
# tenths of a point apart (`fast`'s) can be told apart. The high-accuracy presets get a zoomed
# panel: on a 0-100% axis their raw and shielded curves lie on each other.
COLORS = {"paper": "#7f7f7f", "paper_td3": "#d62728", "fast": "#1f77b4", "paper_td3 + qnorm": "#9467bd", "fast + qnorm": "#2ca02c"}
KIND_STYLE = {"raw": {"ls": "-", "marker": "o", "ms": 4}, "shielded": {"ls": "--", "marker": "^", "ms": 5, "mfc": "white"}}
ZOOM_PRESETS = ("fast", "fast + qnorm")
ZOOM_YLIM = (88, 100)


def table1_series():
    series = []
    for p in PRESETS:
        raw = {r["env_steps"]: r for r in load_json(p["raw"])}
        shielded = {r["env_steps"]: r for r in load_json(p["shielded"])} if p["shielded"] else {}
        series.append({"preset": p, "raw": raw, "shielded": shielded, "episodes": episodes_at(p["seeds"])})
    return series


def table1_markdown(series):
    rows_md = []
    for s in series:
        p, raw, shielded, episodes = s["preset"], s["raw"], s["shielded"], s["episodes"]
        lines = [f"**`{p['name']}`**: {p['what']} ([{p['doc'].split('/')[-1][:-3]}]({p['doc']}); "
                 f"files: `{os.path.dirname(p['raw'])}/`).", "",
                 "| env steps | episodes | seeds | raw 2 cm min / max / mean | shielded 2 cm min / max / mean | shield - raw (mean) |",
                 "| --- | --- | --- | --- | --- | --- |"]
        # Long runs: every 100k, the first and last checkpoints and the peaks (the figure has them all).
        all_steps = sorted(raw)
        peaks = {max(d, key=lambda st: d[st]["0.02"]["mean"]) for d in (raw, shielded) if d}
        shown = [st for st in all_steps if len(all_steps) <= 24 or st % 100000 == 0 or st in peaks or st in (all_steps[0], all_steps[-1])]
        if len(shown) < len(all_steps):
            lines[0] += f" {len(shown)} of its {len(all_steps)} checkpoints: every 100k, the first, the last and the peaks."
        for steps in shown:
            r = raw[steps]["0.02"]
            sh = shielded.get(steps, {}).get("0.02")
            ep = episodes.get(steps)
            cell = lambda x: f"{100 * x['min']:.1f} / {100 * x['max']:.1f} / **{100 * x['mean']:.1f}%**" if x else "-"
            gain = f"{100 * (sh['mean'] - r['mean']):+.1f} points" if sh else "-"
            lines.append(f"| {steps:,} | {f'{ep:,.0f}' if ep else '-'} | {raw[steps]['seeds']} | {cell(r)} | {cell(sh)} | {gain} |")
        rows_md.append("\n".join(lines))
    return rows_md


def table1_figure(series):
    fig, (ax_ep, ax_st, ax_zoom) = plt.subplots(1, 3, figsize=(17, 5.6), gridspec_kw={"width_ratios": [1, 1, 0.8]})
    ax_ep.fill_between(PAPER_TABLE1["episodes"], PAPER_TABLE1["min"], PAPER_TABLE1["max"], color="0.8", label="paper, min-max")
    ax_ep.plot(PAPER_TABLE1["episodes"], PAPER_TABLE1["mean"], "k-s", ms=4, label="paper, mean")
    for s in series:
        name = s["preset"]["name"]
        for kind in ("raw", "shielded"):
            data = s[kind]
            pts = [st for st in sorted(s["raw"]) if st in data]
            if not pts:
                continue
            style = dict(KIND_STYLE[kind], color=COLORS[name], label=f"{name} {kind}")
            mean = [100 * data[st]["0.02"]["mean"] for st in pts]
            ax_st.plot(pts, mean, **style)
            if name in ZOOM_PRESETS:
                ax_zoom.plot(pts, mean, **style)
            with_ep = [st for st in pts if st in s["episodes"]]
            if with_ep:
                ax_ep.plot([s["episodes"][st] for st in with_ep], [100 * data[st]["0.02"]["mean"] for st in with_ep], **style)
    ax_st.axhline(90, color="k", lw=0.8, ls=":", label="paper at 9,900 episodes (90%)")
    ax_zoom.axhline(90, color="k", lw=0.8, ls=":")
    ax_ep.set_xscale("log")
    ax_ep.set_xlabel("episodes (log)")
    ax_st.set_xlabel("env steps")
    ax_zoom.set_xlabel("env steps")
    titles = ((ax_ep, "Table I: mean accuracy at 2 cm over episodes", (0, 100)),
              (ax_st, "the presets over env steps (300 held-out trials)", (0, 100)),
              (ax_zoom, f"{' and '.join(ZOOM_PRESETS)}, zoomed ({ZOOM_YLIM[0]}-{ZOOM_YLIM[1]}%)", ZOOM_YLIM))
    for a, t, ylim in titles:
        a.set_ylabel("success at 2 cm [%]")
        a.set_ylim(*ylim)
        a.set_title(t, fontsize=10)
        a.grid(alpha=0.3)
    # One legend for the three panels, under them: inside, it covered curves.
    handles, labels = {}, []
    for a in (ax_ep, ax_st):
        for h, l in zip(*a.get_legend_handles_labels()):
            if l not in handles:
                handles[l] = h
                labels.append(l)
    fig.legend([handles[l] for l in labels], labels, loc="lower center", ncol=5, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.17, 1, 1))
    return fig


def table1(out_dir):
    series = table1_series()
    fig = table1_figure(series)
    png = os.path.join(out_dir, "table1.png")
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return table1_markdown(series), series, png


# ---- (b) Fig. 3 ----
def _plot_training():
    """tools/plot_training.py as a module: its CSV reader, moving average and normalization."""
    spec = importlib.util.spec_from_file_location("plot_training", os.path.join(ROOT, "tools/plot_training.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


FIG3_TOLERANCE_STYLE = {"0.01": ":", "0.02": "-", "0.05": "--"}


def fig3_figure(runs, window=100):
    """The paper's Fig. 3 as tools/plot_training.py draws it (the same curves from the same files),
    with one legend under the panels instead of one inside each, where it covered the curves."""
    pt = _plot_training()
    fig, axes = plt.subplots(1, 4, figsize=(18, 4.6))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    seeds = []
    for i, run in enumerate(runs):
        rows = pt.read_csv(os.path.join(ROOT, run, "episodes.csv"))
        if not rows:
            continue
        label, color = os.path.basename(os.path.normpath(run)), colors[i % len(colors)]
        seeds.append((label, color))
        ep = [int(r["episode"]) for r in rows]
        axes[0].plot(ep, pt.normalize(pt.moving_average([float(r["mean_q"]) for r in rows], window)), color=color)
        axes[1].plot(ep, pt.normalize(pt.moving_average([float(r["return"]) for r in rows], window)), color=color)
        axes[2].plot(ep, pt.moving_average([float(r["final_error"]) for r in rows], window), color=color)
        evals_path = os.path.join(ROOT, run, "evals.csv")
        if os.path.exists(evals_path):
            ev = pt.read_csv(evals_path)
            steps = [int(r["env_steps"]) for r in ev]
            for tol, ls in FIG3_TOLERANCE_STYLE.items():
                axes[3].plot(steps, [100 * float(r["success_" + tol]) for r in ev], ls=ls, marker=".", color=color)
    for a, title, xl in zip(axes, ("(a) normalized Q-value", "(b) normalized reward", "(c) final hand error [m]", "evaluation success [%]"),
                            ("episode", "episode", "episode", "env steps")):
        a.set_title(title)
        a.set_xlabel(xl)
        a.grid(alpha=0.3)
    handles = [Line2D([], [], color=c, lw=2) for _, c in seeds]
    labels = [l for l, _ in seeds]
    handles += [Line2D([], [], color="k", ls=ls, marker=".") for ls in FIG3_TOLERANCE_STYLE.values()]
    labels += [f"success at {tol} m (panel d)" for tol in FIG3_TOLERANCE_STYLE]
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    return fig


def fig3(out_dir):
    pngs = {}
    for name, runs in FIG3_RUNS.items():
        png = os.path.join(out_dir, f"fig3_{name}.png")
        fig = fig3_figure(runs)
        fig.savefig(png, dpi=110)
        plt.close(fig)
        pngs[name] = png
    return pngs


# ---- (c) the tasks ----
class Servers:
    """poise-ik-server (the default robot and its shipped policy) and `poise view` on free loopback ports."""

    def __init__(self, bin_dir):
        self.procs = []
        ik = self._start([os.path.join(bin_dir, "poise-ik-server"), "--port", "0"], r"listening on (\S+)")
        self.view_url = self._start([os.path.join(bin_dir, "poise"), "view", "--server", ik, "--listen", "127.0.0.1:0"],
                                    r"view: (http://\S+)")

    def _start(self, argv, pattern):
        p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        self.procs.append(p)
        line = p.stdout.readline()  # each prints its address on its first line
        m = re.search(pattern, line)
        if not m:
            self.stop()
            raise RuntimeError(f"{os.path.basename(argv[0])} did not start: {line!r}")
        return m.group(1)

    def post(self, path, body):
        req = urllib.request.Request(self.view_url + path.lstrip("/"), data=json.dumps(body).encode(), method="POST",
                                     headers={"Content-Type": "application/json"})
        with urllib.request.urlopen(req, timeout=30) as r:
            return json.load(r)

    def get(self, path):
        with urllib.request.urlopen(self.view_url + path.lstrip("/"), timeout=30) as r:
            return json.load(r)

    def stop(self):
        for p in self.procs:
            p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()


def policy_episode(bin_dir, goal, shield):
    cmd = [os.path.join(bin_dir, "poise"), "eval", "--policy", os.path.join(ROOT, TASK_POLICY), "--goal", *map(str, goal)]
    if shield:
        cmd.append("--shield")
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=120)
    return json.loads(out.stdout)


def draw_task(task, answers, model, png):
    fig = plt.figure(figsize=(16, 8.5))
    grid = fig.add_gridspec(2, 3)
    ax3d = fig.add_subplot(grid[0, 0], projection="3d")
    ax_zmp = fig.add_subplot(grid[0, 1])
    ax_margin = fig.add_subplot(grid[0, 2])
    goal = task["goal"]
    for route, a in answers.items():
        color, style = ROUTE_STYLE[route]
        hand = [s["hand_W"] for s in a["steps"]]
        ax3d.plot([h[0] for h in hand], [h[1] for h in hand], [h[2] for h in hand], style, color=color, label=route)
        zmp = [s["zmp_W"] for s in a["steps"]]
        ax_zmp.plot([z[0] for z in zmp], [z[1] for z in zmp], style, color=color, marker=".", ms=3, label=route)
        ax_margin.plot(range(len(a["steps"])), [1000 * s["margin"] for s in a["steps"]], style, color=color, label=route)
    start = answers["IK service"]["steps"][0]["hand_W"]
    ax3d.scatter(*[[v] for v in start], color="k", marker="s", label="hand at the start")
    ax3d.scatter(*[[v] for v in goal], color="#2ca02c", marker="*", s=120, label="goal")
    ax3d.set_xlabel("x [m]")
    ax3d.set_ylabel("y [m]")
    ax3d.set_zlabel("z [m]")
    ax3d.set_title("hand path (W)")
    ax3d.legend(fontsize=7)
    poly = model["support_polygon_W"] + [model["support_polygon_W"][0]]
    ax_zmp.fill([p[0] for p in poly], [p[1] for p in poly], color="#2ca02c", alpha=0.12, label="support polygon")
    ax_zmp.plot([p[0] for p in poly], [p[1] for p in poly], color="#2ca02c")
    for sole in model["soles"]:
        c = sole["corners_W"]
        order = [c[0], c[1], c[3], c[2], c[0]]
        ax_zmp.plot([p[0] for p in order], [p[1] for p in order], color="0.5", lw=0.8)
    ax_zmp.set_aspect("equal")
    ax_zmp.set_xlabel("x [m]")
    ax_zmp.set_ylabel("y [m]")
    ax_zmp.set_title("ZMP path on the ground (W)")
    ax_zmp.legend(fontsize=7)
    ax_margin.axhline(0, color="k", lw=0.8)
    ax_margin.set_xlabel("control period (0.1 s)")
    ax_margin.set_ylabel("ZMP margin to the polygon edge [mm]")
    ax_margin.set_title("stability margin over time (< 0: outside)")
    ax_margin.legend(fontsize=7)
    groups = JOINT_GROUPS
    group_style = {"torso": "-", "right arm": "--", "left arm": ":"}
    for col, route in enumerate(answers):
        ax = fig.add_subplot(grid[1, col])
        steps = answers[route]["steps"]
        for j, name in enumerate(model["actuated_joints"]):
            group = next(g for g, prefixes in groups.items() if name.startswith(prefixes))
            ax.plot(range(len(steps)), [s["q"][name] for s in steps], group_style[group], color=plt.cm.tab20(j % 20), label=name)
        ax.set_title(f"joint angles: {route}")
        ax.set_xlabel("control period (0.1 s)")
        ax.set_ylabel("rad")
        if col == 2:
            ax.legend(fontsize=6, ncol=2, loc="best")
    for ax in fig.axes:
        ax.grid(alpha=0.3)
    fig.suptitle(f"Task '{task['key']}': {task['title']}; goal {goal} m, right hand, from the nominal pose")
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)


def tasks(bin_dir, out_dir):
    servers = Servers(bin_dir)
    try:
        model = servers.get("/api/model")
        results = []
        for task in TASKS:
            answers = {
                "policy, raw": policy_episode(bin_dir, task["goal"], shield=False),
                "policy, shielded": policy_episode(bin_dir, task["goal"], shield=True),
                "IK service": servers.post("/api/solve", {"hand": "right", "goal": task["goal"]}),
            }
            for route, a in answers.items():
                if "error" in a:
                    raise RuntimeError(f"task {task['key']}, {route}: {a['error']}")
            with open(os.path.join(out_dir, f"task_{task['key']}.json"), "w") as f:
                json.dump({"task": task, "answers": answers}, f, indent=1)
            png = os.path.join(out_dir, f"task_{task['key']}.png")
            draw_task(task, answers, model, png)
            results.append((task, answers, png))
        return model, results
    finally:
        servers.stop()


def screenshot(bin_dir, out_dir):
    r = subprocess.run(["node", os.path.join(ROOT, "tests/view/view_browser_test.mjs"), "--bin", bin_dir, "--out", out_dir,
                        "--robot", os.path.join(ROOT, "models/poise_humanoid.yaml")], capture_output=True, text=True, timeout=300)
    png = os.path.join(out_dir, "view_poise_humanoid.png")
    if r.returncode == 0 and os.path.exists(png):
        return png, None
    return None, (r.stdout + r.stderr).strip().splitlines()[-1:] or ["no output"]


# ---- paper.md ----
JOINT_GROUPS = {"torso": ("abs_", "bust_"), "right arm": ("r_",), "left arm": ("l_",)}


def joint_motion(answer, model, prefixes):
    first, last = answer["steps"][0]["q"], answer["steps"][-1]["q"]
    return sum(abs(last[n] - first[n]) for n in model["actuated_joints"] if n.startswith(prefixes))


def task_row(route, a):
    safe = all(s.get("safe", True) for s in a["steps"]) and a["min_stability_margin"] > 0
    return (f"| {route} | {a['status']} | {1000 * a['final_error']:.2f} mm | {len(a['steps']) - 1} | "
            f"{1000 * a['min_stability_margin']:.1f} mm | {1000 * a['min_collision_distance']:.1f} mm | {'yes' if safe else '**no**'} |")


def peak(series, kind):
    data = series[kind]
    if not data:
        return None
    steps = max(data, key=lambda st: (data[st]["0.02"]["mean"], -st))
    return steps, 100 * data[steps]["0.02"]["mean"], data[steps]["seeds"]


def write_doc(doc_path, fig_dir, table_md, series, table_png, fig3_pngs, model, task_results, view_png, view_note, commit):
    link = lambda p: os.path.relpath(p, os.path.dirname(doc_path))
    by_name = {s["preset"]["name"]: s for s in series}
    td3_raw, td3_sh = peak(by_name["paper_td3"], "raw"), peak(by_name["paper_td3"], "shielded")
    paper_raw = peak(by_name["paper"], "raw")
    fast = by_name["fast"]
    fast_first = min(fast["raw"])
    full = max(r["seeds"] for r in fast["raw"].values())
    fast_later = [100 * fast["raw"][st]["0.02"]["mean"] for st in sorted(fast["raw"]) if st != fast_first and fast["raw"][st]["seeds"] == full]
    td3_last = max(by_name["paper_td3"]["raw"])
    td3_last_mean = 100 * by_name["paper_td3"]["raw"][td3_last]["0.02"]["mean"]
    lines = [
        "# The paper's results, reproduced",
        "",
        f"Generated by `build/bin/poise report` (tools/report.py) on {datetime.date.today().isoformat()} at commit {commit}, from the",
        "committed runs under `docs/results/` and the shipped policies. Every number and point below comes from those files",
        "or from the answers recorded beside the figures; nothing is typed in.",
        "",
    ]
    if view_png:
        lines += [f"![the web view: the default robot after an IK answer]({link(view_png)})", "",
                  "The web view (`poise view`, [view.md](view.md)) after the IK service's answer to the goal (0.15, -0.12, 0.55) m;",
                  "this picture is the browser test's own screenshot, taken after it checked the drawn hand against the answer.", ""]
    else:
        lines += [f"The web view's screenshot was not taken: {view_note}", ""]
    lines += [
        "## Table I: accuracy over training",
        "",
        "Success at 2 cm on 300 held-out trials (final hand error under 2 cm, every step stable and collision-free); min / max",
        "/ mean over the seeds at each checkpoint. The paper's Table I is over episodes of its own robot and episode length;",
        "ours is over env steps, with the episode count where the run logged it.",
        "",
        "| the paper (Phaniteja et al., Table I) | " + " | ".join(f"{e:,}" for e in PAPER_TABLE1["episodes"]) + " |",
        "| --- | " + " | ".join("---" for _ in PAPER_TABLE1["episodes"]) + " |",
        "| min / max | " + " | ".join(f"{a}-{b}%" for a, b in zip(PAPER_TABLE1["min"], PAPER_TABLE1["max"])) + " |",
        "| mean | " + " | ".join(f"{m}%" for m in PAPER_TABLE1["mean"]) + " |",
        "",
    ]
    for md in table_md:
        lines += [md, ""]
    lines += [
        f"![Table I as curves]({link(table_png)})",
        "",
        "Raw runs are solid lines with dots, shielded ones dashed with open triangles. The right panel zooms on",
        f"{' and '.join(f'`{p}`' for p in ZOOM_PRESETS)}, whose raw and shielded curves lie a few tenths of a point apart (the tables'",
        "last column gives the gap at each checkpoint).",
        "",
        f"- `paper`, as published, never learns here: its best checkpoint is {paper_raw[1]:.1f}% at {paper_raw[0]:,} env steps",
        "  (its critic diverges; research 17-19).",
        f"- `paper_td3` reaches {td3_sh[1]:.1f}% mean through the shield at {td3_sh[0]:,} env steps, the paper's 90%, but",
        f"  raw it peaks at {td3_raw[1]:.1f}% ({td3_raw[0]:,}) and falls to {td3_last_mean:.1f}% by {td3_last:,}: the collapse",
        "  research 25 analyses. The paper reports its 90% for the policy itself.",
        f"- `paper_td3` with the actor's -Q normalised peaks at {peak(by_name['paper_td3 + qnorm'], 'raw')[1]:.1f}% raw "
        f"({peak(by_name['paper_td3 + qnorm'], 'raw')[0]:,}) and falls to {100 * by_name['paper_td3 + qnorm']['raw'][max(by_name['paper_td3 + qnorm']['raw'])]['0.02']['mean']:.1f}%",
        f"  by {max(by_name['paper_td3 + qnorm']['raw']):,}: its critic diverges (research 27).",
        f"- `fast`, a small correction on the classical base, starts at {100 * fast['raw'][fast_first]['0.02']['mean']:.1f}% raw at",
        f"  {fast_first:,} env steps, where the critic-only burn-in leaves the policy its base; later checkpoints with all",
        f"  {full} seeds are at {min(fast_later):.1f}-{max(fast_later):.1f}% raw. Trial by trial it is level with its base, not",
        "  better (research 25).",
        f"- `fast` with the normalised actor loss stays at {min(100 * r['0.02']['mean'] for r in by_name['fast + qnorm']['raw'].values()):.1f}-"
        f"{max(100 * r['0.02']['mean'] for r in by_name['fast + qnorm']['raw'].values()):.1f}% raw at every checkpoint to "
        f"{max(by_name['fast + qnorm']['raw']):,} (one seed; research 27).",
        "",
        "## Fig. 3: training curves",
        "",
        "Normalized Q-value, normalized reward and final hand error per episode (moving averages of 100), and the run's own",
        "evaluation success over env steps, for every seed that logged its episodes (tools/plot_training.py). The shipped",
        "`fast` runs' logs hold no per-episode records (their evals.csv has no episode counts), so they have no Fig. 3.",
        "",
    ]
    for name, png in fig3_pngs.items():
        lines += [f"**`{name}`** (seeds: {', '.join('`' + s + '`' for s in FIG3_RUNS[name])}):", "", f"![Fig. 3, {name}]({link(png)})", ""]
    lines += [
        "Min-max normalization hides the sign of Q: for `paper`, Q turns positive (a diverging critic, since every reward",
        "but the bonus is negative); research 17 draws it raw.",
        "",
        "## Figs. 4-6: three reaching tasks",
        "",
        f"The default robot, right hand, from its nominal pose. Three answers per goal: the paper networks' policy",
        f"(`{TASK_POLICY}`) raw, as Table I runs it, and through the safety shield (`poise eval --goal`), each stopping",
        "within 1 cm or after 150 steps; and the IK service's answer (its defaults: refinement first, 1 mm). The answers",
        f"are recorded beside the figures (`{link(fig_dir)}/task_*.json`).",
        "",
    ]
    for task, answers, png in task_results:
        lines += [f"### {task['title'].capitalize()}: goal {task['goal']} m", "", f"![task {task['key']}]({link(png)})", "",
                  "| answer | status | final error | steps | min ZMP margin | min clearance | every step safe |",
                  "| --- | --- | --- | --- | --- | --- | --- |"]
        lines += [task_row(route, a) for route, a in answers.items()]
        raw, sh, ik = answers["policy, raw"], answers["policy, shielded"], answers["IK service"]
        sentences = []
        raw_safe = raw["min_stability_margin"] > 0
        sentences.append(f"The raw policy ends {1000 * raw['final_error']:.1f} mm from the goal after {len(raw['steps']) - 1} steps"
                         + ("" if raw_safe else f", and its ZMP leaves the support polygon (margin {1000 * raw['min_stability_margin']:.1f} mm): "
                            "a step Table I counts as a failure and a robot would not survive"))
        sentences.append(f"through the shield it ends {1000 * sh['final_error']:.1f} mm away with a margin of at least "
                         f"{1000 * sh['min_stability_margin']:.1f} mm")
        sentences.append(f"the IK service reaches {1000 * ik['final_error']:.3f} mm in {len(ik['steps']) - 1} steps, its ZMP at least "
                         f"{1000 * ik['min_stability_margin']:.1f} mm inside")
        if raw["steps"] == sh["steps"]:
            sentences[1] = "the shield never intervened, so the shielded answer is the same"
        motion = {route: {g: joint_motion(a, model, prefixes) for g, prefixes in JOINT_GROUPS.items()} for route, a in answers.items()}
        sentences.append("joint motion (sum of |q_end - q_start|, rad) torso / right arm / left arm: " + "; ".join(
            f"{route} {m['torso']:.2f} / {m['right arm']:.2f} / {m['left arm']:.2f}" for route, m in motion.items()))
        lines += ["", sentences[0] + "; " + sentences[1] + "; " + sentences[2] + ".", "", "J" + sentences[3][1:] + ".", ""]
    lines += [
        "The paper's Figs. 4-6 show the other arm helping the balance. Here the left arm's share of the motion says how",
        "much each answer uses it; the joint panels show when (dotted lines).",
        "",
    ]
    with open(doc_path + ".tmp", "w") as f:
        f.write("\n".join(lines))
    os.replace(doc_path + ".tmp", doc_path)


def main():
    ap = argparse.ArgumentParser(prog="poise report", description=__doc__.split("\n")[0])
    ap.add_argument("--bin", default=os.path.join(ROOT, "build/bin"))
    ap.add_argument("--out", default=os.path.join(ROOT, "docs"), help="writes OUT/paper.md and OUT/paper/*")
    args = ap.parse_args()
    bin_dir = os.path.abspath(args.bin)
    for exe in ("poise", "poise-ik-server"):
        if not os.access(os.path.join(bin_dir, exe), os.X_OK):
            sys.exit(f"report: --bin: {bin_dir} has no {exe} (run scripts/build.sh)")
    fig_dir = os.path.join(os.path.abspath(args.out), "paper")
    os.makedirs(fig_dir, exist_ok=True)
    commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip() or "unknown"
    table_md, series, table_png = table1(fig_dir)
    print(f"report: Table I -> {rel(table_png)}")
    fig3_pngs = fig3(fig_dir)
    print(f"report: Fig. 3 -> {', '.join(rel(p) for p in fig3_pngs.values())}")
    model, task_results = tasks(bin_dir, fig_dir)
    print(f"report: tasks -> {', '.join(rel(p) for _, _, p in task_results)}")
    view_png, view_note = screenshot(bin_dir, fig_dir)
    print(f"report: view -> {rel(view_png) if view_png else 'not taken: ' + ' '.join(view_note)}")
    doc = os.path.join(os.path.abspath(args.out), "paper.md")
    write_doc(doc, fig_dir, table_md, series, table_png, fig3_pngs, model, task_results, view_png, view_note and " ".join(view_note), commit)
    print(f"report: {rel(doc)}")


if __name__ == "__main__":
    main()
