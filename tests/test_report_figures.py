#!/usr/bin/env python3
"""The report's figures can be read (tools/report.py, from the committed runs; no binary needed):
in Table I's figure every preset's raw and shielded curves differ in line and marker and lie at
least 3 pixels apart on some panel (`fast`'s are a few tenths of a point apart: on a 0-100% axis
they lay on each other); in Table I's and Fig. 3's figures no legend covers a curve (no point of
any drawn line, sampled along its segments, falls inside a legend's box).
usage: test_report_figures.py   (run with /usr/bin/python3: Debian's python3-matplotlib)"""
import importlib.util
import os
import statistics
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
spec = importlib.util.spec_from_file_location("report", os.path.join(ROOT, "tools/report.py"))
report = importlib.util.module_from_spec(spec)
spec.loader.exec_module(report)
failures = []


def display_points(line, per_segment=20):
    """The line's points in display pixels, with `per_segment` samples along each segment."""
    xy = [p for p in line.get_transform().transform(line.get_xydata()) if all(v == v for v in p)]
    out = []
    for (x0, y0), (x1, y1) in zip(xy, xy[1:]):
        out += [(x0 + (x1 - x0) * k / per_segment, y0 + (y1 - y0) * k / per_segment) for k in range(per_segment)]
    return out + xy[-1:]


def legends_cover_no_curve(fig, name):
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    legends = list(fig.legends) + [a.get_legend() for a in fig.axes if a.get_legend()]
    if not legends:
        failures.append(f"{name}: no legend at all")
    for leg in legends:
        box = leg.get_window_extent(renderer)
        for ax in fig.axes:
            for line in ax.get_lines():
                inside = [p for p in display_points(line) if box.contains(*p)]
                if inside:
                    failures.append(f"{name}: the legend ({box.x0:.0f}-{box.x1:.0f}, {box.y0:.0f}-{box.y1:.0f} px) covers "
                                    f"'{line.get_label()}' in '{ax.get_title()}' ({len(inside)} points)")
                    break


def raw_and_shielded_apart(fig, series):
    fig.canvas.draw()
    for s in series:
        name = s["preset"]["name"]
        if not s["shielded"]:
            continue
        best = 0.0
        for ax in fig.axes:
            lines = {l.get_label(): l for l in ax.get_lines()}
            raw, sh = lines.get(f"{name} raw"), lines.get(f"{name} shielded")
            if not raw or not sh:
                continue
            if raw.get_linestyle() == sh.get_linestyle() or raw.get_marker() == sh.get_marker():
                failures.append(f"Table I, '{ax.get_title()}': {name} raw and shielded share a line style or marker")
            sh_at = {x: y for x, y in sh.get_xydata()}
            both = [(x, y, sh_at[x]) for x, y in raw.get_xydata() if x in sh_at]
            gaps = [abs(ax.transData.transform((x, a))[1] - ax.transData.transform((x, b))[1]) for x, a, b in both]
            best = max(best, statistics.median(gaps))
        if best < 3.0:
            failures.append(f"Table I: {name} raw and shielded are at most {best:.1f} px apart (median) on every panel")
        else:
            print(f"  {name}: raw and shielded {best:.1f} px apart (median, on the panel that separates them most)")


series = report.table1_series()
table_fig = report.table1_figure(series)
raw_and_shielded_apart(table_fig, series)
legends_cover_no_curve(table_fig, "Table I")
for name, runs in report.FIG3_RUNS.items():
    legends_cover_no_curve(report.fig3_figure(runs), f"Fig. 3 {name}")
rows = report.table1_markdown(series)
if not all("shield - raw" in md for md in rows):
    failures.append("Table I's tables lack the shield - raw column")
if failures:
    sys.exit("report figures:\n  " + "\n  ".join(failures))
print("report figures ok: raw and shielded told apart, no legend over a curve")
