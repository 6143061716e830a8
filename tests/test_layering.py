#!/usr/bin/env python3
"""The layering holds: every project include points down (or sideways within a folder).

common < proto < replay, actor < learner; ik uses actor; deploy wires everything. A file in a
folder may include only headers of its own folder and of the folders listed as its lower layers.
tests/ and bench/ may include anything."""
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
LOWER = {
    "common": set(),
    "proto": {"common"},
    "replay": {"common", "proto"},
    "actor": {"common", "proto"},
    "learner": {"common", "proto", "replay", "actor"},
    "ik": {"common", "actor"},
    "deploy": {"common", "proto", "replay", "actor", "learner", "ik"},
}
INCLUDE = re.compile(r'^\s*#\s*include\s+"([a-z_]+)/[^"]+"', re.M)

bad = []
for layer, lower in LOWER.items():
    for path in sorted((ROOT / layer).glob("*")):
        if path.suffix not in (".h", ".cpp", ".in"):
            continue
        for target in INCLUDE.findall(path.read_text()):
            if target != layer and target in LOWER and target not in lower:
                bad.append(f"{path.relative_to(ROOT)} includes {target}/ (allowed: {layer}, {', '.join(sorted(lower)) or 'nothing else'})")
if bad:
    print("upward includes:\n  " + "\n  ".join(bad))
    sys.exit(1)
print(f"layering ok: {', '.join(LOWER)}")
