#!/usr/bin/env python3
"""Sanity check of models/poise_humanoid.urdf and models/poise_humanoid.yaml (stdlib only).

Why: the default robot is hand-designed; this script catches mistakes before the C++ loader sees
them. It checks the URDF structure (27 revolute joints, rpy = 0 origins, basis axes, limits,
positive-definite inertias obeying the triangle inequality), prints the total mass, the height from
sole to head top and the whole-body CoM at the zero pose (in the base frame: right sole centre),
and, with its own FK, the smallest surface distance between capsules of non-adjacent, non-ignored
links at the zero and nominal poses (must be > 0). Exits non-zero on any failure.
Usage: python3 check_urdf.py [robot.yaml]
"""
import json
import math
import os
import re
import sys
import xml.etree.ElementTree as ET

failures = []


def expect(cond, what):
    if not cond:
        failures.append(what)


def flow(text):  # a YAML flow value of this file's subset -> python, by quoting the bare words
    return json.loads(re.sub(r"(?<![\w.\-])([A-Za-z_][\w.]*)", r'"\1"', text))


def parse_yaml(path):  # block mappings/sequences whose leaves are flow values
    rows = [(len(l) - len(l.lstrip()), l.split("#")[0].strip()) for l in open(path)]
    rows = [r for r in rows if r[1]]

    def block(i, ind):
        if rows[i][1].startswith("- "):
            out = []
            while i < len(rows) and rows[i][0] == ind and rows[i][1].startswith("- "):
                out.append(flow(rows[i][1][2:]))
                i += 1
            return out, i
        out = {}
        while i < len(rows) and rows[i][0] == ind:
            key, rest = rows[i][1].split(":", 1)
            if rest.strip():
                out[key], i = flow(rest.strip()), i + 1
            else:
                out[key], i = block(i + 1, rows[i + 1][0])
        return out, i

    return block(0, 0)[0]


def vec(s):
    return [float(x) for x in s.split()]


def add(a, b):
    return [x + y for x, y in zip(a, b)]


def sub(a, b):
    return [x - y for x, y in zip(a, b)]


def dot(a, b):
    return sum(x * y for x, y in zip(a, b))


def mat_vec(R, v):
    return [dot(row, v) for row in R]


def mat_mul(A, B):
    return [[sum(A[i][k] * B[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def rot(axis, q):  # rotation about a unit axis (Rodrigues)
    x, y, z = axis
    c, s, t = math.cos(q), math.sin(q), 1 - math.cos(q)
    return [[t * x * x + c, t * x * y - s * z, t * x * z + s * y],
            [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
            [t * x * z - s * y, t * y * z + s * x, t * z * z + c]]


def seg_dist(p1, q1, p2, q2):  # closest distance between segments p1q1 and p2q2 (Ericson 5.1.9)
    d1, d2, r = sub(q1, p1), sub(q2, p2), sub(p1, p2)
    a, e, f = dot(d1, d1), dot(d2, d2), dot(d2, r)
    clamp = lambda v: min(1.0, max(0.0, v))
    if a < 1e-12 and e < 1e-12:
        s = t = 0.0
    elif a < 1e-12:
        s, t = 0.0, clamp(f / e)
    else:
        c = dot(d1, r)
        if e < 1e-12:
            s, t = clamp(-c / a), 0.0
        else:
            b = dot(d1, d2)
            den = a * e - b * b
            s = clamp((b * f - c * e) / den) if den > 1e-12 else 0.0
            t = (b * s + f) / e
            if t < 0:
                s, t = clamp(-c / a), 0.0
            elif t > 1:
                s, t = clamp((b - c) / a), 1.0
    w = sub(add(p1, [s * x for x in d1]), add(p2, [t * x for x in d2]))
    return math.sqrt(dot(w, w))


yaml_path = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(os.path.abspath(__file__)), "poise_humanoid.yaml")
cfg = parse_yaml(yaml_path)
robot = ET.parse(os.path.join(os.path.dirname(yaml_path), cfg["urdf"])).getroot()
links = {l.get("name"): l for l in robot.findall("link")}
joints = robot.findall("joint")
revolute = [j for j in joints if j.get("type") == "revolute"]
child_of = {j.find("child").get("link"): j for j in joints}
limits = {}
expect(len(revolute) == 27, "expected 27 revolute joints, got %d" % len(revolute))
for j in revolute:
    name, lim = j.get("name"), j.find("limit")
    expect(j.find("origin").get("rpy") == "0 0 0", name + ": origin rpy is not 0 0 0")
    expect(j.find("axis").get("xyz") in ("1 0 0", "0 1 0", "0 0 1"), name + ": axis is not a unit x/y/z")
    limits[name] = (float(lim.get("lower")), float(lim.get("upper")))
    expect(limits[name][0] < limits[name][1], name + ": lower >= upper")
    expect(float(lim.get("effort")) > 0 and float(lim.get("velocity")) > 0, name + ": effort/velocity")
roots = [n for n in links if n not in child_of]
expect(roots == ["pelvis"], "root links: %s" % roots)

total_mass = 0.0
for name, l in links.items():
    expect(all(l.find(t) is not None for t in ("inertial", "visual", "collision")), name + ": inertial/visual/collision missing")
    m = float(l.find("inertial/mass").get("value"))
    I = l.find("inertial/inertia")
    ixx, iyy, izz = (float(I.get(k)) for k in ("ixx", "iyy", "izz"))
    expect(all(float(I.get(k)) == 0 for k in ("ixy", "ixz", "iyz")), name + ": off-diagonal inertia")
    expect(m > 0 and min(ixx, iyy, izz) > 0 and ixx + iyy >= izz and iyy + izz >= ixx and ixx + izz >= iyy,
           name + ": inertia not positive definite or violates the triangle inequality")
    total_mass += m


def fk(q):  # link -> (R, p) in the pelvis frame
    out = {"pelvis": ([[1, 0, 0], [0, 1, 0], [0, 0, 1]], [0.0, 0.0, 0.0])}

    def pose(link):
        if link not in out:
            j = child_of[link]
            R, p = pose(j.find("parent").get("link"))
            Rj = rot(vec(j.find("axis").get("xyz")), q.get(j.get("name"), 0.0))
            out[link] = (mat_mul(R, Rj), add(p, mat_vec(R, vec(j.find("origin").get("xyz")))))
        return out[link]

    for n in links:
        pose(n)
    return out


def to_base(T, v, foot=cfg["feet"][cfg["base_foot"]]):  # a point in the pelvis frame -> base frame
    R, p = T[foot["link"]]
    origin = add(p, mat_vec(R, foot["sole_center"]))
    return [dot([R[0][i], R[1][i], R[2][i]], sub(v, origin)) for i in range(3)]


def com(T):
    acc = [0.0, 0.0, 0.0]
    for name, l in links.items():
        R, p = T[name]
        c = add(p, mat_vec(R, vec(l.find("inertial/origin").get("xyz"))))
        acc = add(acc, [float(l.find("inertial/mass").get("value")) * x for x in c])
    return to_base(T, [x / total_mass for x in acc])


def min_capsule_distance(T):
    caps = [(c["link"], [add(T[c["link"]][1], mat_vec(T[c["link"]][0], c[k])) for k in "ab"], c["radius"])
            for c in cfg["collision"]["capsules"]]
    skip = {frozenset(p) for p in cfg["collision"]["ignore_pairs"]}
    skip |= {frozenset((j.find("parent").get("link"), j.find("child").get("link"))) for j in joints}
    best = (float("inf"), None)
    for i, (la, sa, ra) in enumerate(caps):
        for lb, sb, rb in caps[i + 1:]:
            if la != lb and frozenset((la, lb)) not in skip:
                best = min(best, (seg_dist(sa[0], sa[1], sb[0], sb[1]) - ra - rb, "%s-%s" % (la, lb)))
    return best


# Config cross-checks.
for name in cfg["actuated_joints"] + list(cfg["nominal"]) + list(cfg["stance"]):
    expect(name in limits, "yaml: no joint '%s' in URDF" % name)
for name, v in cfg["nominal"].items():
    expect(name in limits and limits[name][0] <= v <= limits[name][1], "yaml: nominal %s outside limits" % name)
for sec in ("end_effectors", "feet"):
    for k, v in cfg[sec].items():
        expect(v["link"] in links, "yaml: %s.%s.link '%s' not in URDF" % (sec, k, v["link"]))
for c in cfg["collision"]["capsules"]:
    expect(c["link"] in links and 0.02 <= c["radius"] <= 0.07, "yaml: capsule %s" % c)
for pair in cfg["collision"]["ignore_pairs"]:
    expect(all(p in links for p in pair), "yaml: ignore pair %s" % pair)

# Zero pose: rotations are identity, so visual z extents are centre +- half height.
T0 = fk({})
zs = []
for name, l in links.items():
    z = to_base(T0, add(T0[name][1], vec(l.find("visual/origin").get("xyz"))))[2]
    g = l.find("visual/geometry")[0]
    half = {"box": lambda: vec(g.get("size"))[2] / 2, "cylinder": lambda: float(g.get("length")) / 2,
            "sphere": lambda: float(g.get("radius"))}[g.tag]()
    zs += [z - half, z + half]
sole_z, head_top = min(zs), max(zs)
height = head_top - sole_z
expect(abs(sole_z) < 1e-9, "lowest point %.4f is not the sole (base frame z = 0)" % sole_z)
expect(3.5 <= total_mass <= 4.8, "total mass %.3f outside 3.5..4.8 kg" % total_mass)
expect(0.82 <= height <= 0.86, "height %.3f outside 0.82..0.86 m" % height)

print("revolute joints: %d" % len(revolute))
print("total mass: %.3f kg" % total_mass)
print("height sole->head top (zero pose): %.3f m" % height)
print("CoM zero pose (base frame, m): [%.4f, %.4f, %.4f]" % tuple(com(T0)))
Tn = fk(dict(cfg["stance"], **cfg["nominal"]))
print("CoM nominal pose (base frame, m): [%.4f, %.4f, %.4f]" % tuple(com(Tn)))
for label, T in (("zero", T0), ("nominal", Tn)):
    d, pair = min_capsule_distance(T)
    expect(d > 0, "%s pose: capsules %s overlap by %.4f m" % (label, pair, -d))
    print("min capsule distance, %s pose: %.4f m (%s)" % (label, d, pair))
    for side in ("right", "left"):
        ee = cfg["end_effectors"][side]
        R, p = T[ee["link"]]
        print("  %s hand tip (base frame): [%.4f, %.4f, %.4f]" % ((side,) + tuple(to_base(T, add(p, mat_vec(R, ee["tip"]))))))
for f in failures:
    print("FAIL: " + f)
print("OK" if not failures else "%d failure(s)" % len(failures))
sys.exit(1 if failures else 0)
