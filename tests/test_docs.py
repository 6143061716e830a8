#!/usr/bin/env python3
"""The documentation holds together:
- every relative link in README.md and docs/ resolves, and every docs/ path that code, configs,
  scripts, tools or docs mention exists;
- every entry under docs/results/ is cited by some page (README.md or docs/), so nothing kept is
  orphaned;
- the README is a manual of at most 2,000 words;
- the repository speaks of the project only: no words about how the work was organised."""
import pathlib
import re
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
problems = []

try:
    tracked = subprocess.check_output(["git", "ls-files"], cwd=ROOT, text=True).split()
    others = subprocess.check_output(["git", "ls-files", "--others", "--exclude-standard"], cwd=ROOT, text=True).split()
    files = sorted(set(tracked + others))
except (OSError, subprocess.CalledProcessError):  # not a git checkout: every file under the root
    files = [str(p.relative_to(ROOT)) for p in ROOT.rglob("*") if p.is_file() and "build" not in p.parts]
files = [f for f in files if (ROOT / f).is_file()]
TEXT_SUFFIXES = {".md", ".h", ".cpp", ".in", ".py", ".sh", ".yaml", ".yml", ".txt", ".idl", ".proto", ".xml", ""}
texts = {}
for f in files:
    p = ROOT / f
    if p.suffix in TEXT_SUFFIXES and "results" not in p.parts:
        try:
            texts[f] = p.read_text()
        except UnicodeDecodeError:
            pass
pages = {f: t for f, t in texts.items() if f.endswith(".md") and (f == "README.md" or f.startswith("docs/"))}

# 1. Links and docs/ paths.
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")
for f, t in pages.items():
    for target in LINK.findall(t):
        if re.match(r"[a-z]+:", target):
            continue
        if not (ROOT / f).parent.joinpath(target).resolve().exists():
            problems.append(f"{f}: link to {target} does not resolve")
# A mention followed by a pattern character ({a,b}, *, <N>, $var) names a family: not checked.
MENTION = re.compile(r"(?<![\w/.])(docs/[\w./-]*[\w/])(?![\w{*<$\[])")
for f, t in texts.items():
    for path in MENTION.findall(t):
        if path.endswith("_"):
            continue
        if not (ROOT / path).exists():
            problems.append(f"{f}: mentions {path}, which does not exist")

# 2. Every docs/results entry is cited by a page.
results = ROOT / "docs" / "results"
if results.is_dir():
    cited = "\n".join(pages.values())
    for entry in sorted(results.iterdir()):
        if f"results/{entry.name}" not in cited:
            problems.append(f"docs/results/{entry.name} is cited by no page (README.md or docs/)")

# 3. The README's length.
words = len((ROOT / "README.md").read_text().split())
if words > 2000:
    problems.append(f"README.md has {words} words (at most 2,000)")

# 4. No process words (the pattern is assembled so this file does not match itself).
STOP = "st" + "op"
PROCESS = re.compile(r"\b(this|the previous|the next|the last|an earlier|earlier|previous|next|last) " + STOP + r"s?\b"
                     r"|\(issue \d+|\bissue \d+ item\b|review mend|\bsession\b(?! tty)", re.I)
for f, t in texts.items():
    if f == "tests/test_docs.py":
        continue
    for n, line in enumerate(t.splitlines(), 1):
        m = PROCESS.search(line)
        if m and "ppid pgrp session" not in line:
            problems.append(f"{f}:{n}: '{m.group(0)}' speaks of how the work was organised")

if problems:
    print("\n".join(problems))
    sys.exit(1)
print(f"docs ok: {len(pages)} pages, README {words} words")
