#!/usr/bin/env python3
"""Files over 400 lines and functions over 80 lines outside tests (the house rules).

Uses Universal Ctags (`universal-ctags`, installed by setup.sh --dev) for function extents.
  scripts/size_report.py            # the lists; exit 1 when anything is over and unlisted
  scripts/size_report.py --all      # every function, longest first
Exceptions, with the reason, are in README.md's layout section and in ALLOWED below.
"""
import argparse
import json
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
MODULES = ["telemetry", "classifier", "tuning", "mapping", "planner", "sim", "api", "server",
           "clients"]
FILE_LIMIT, FUNCTION_LIMIT = 400, 80
# Over a limit on purpose (README, "Layout"): why, in one line each.
ALLOWED = {
    "classifier/src/TorchClassifier.cpp": "the one LibTorch translation unit (about 35 s each)",
    # Built with -march=native and Eigen renamed: its Eigen-typed layers cannot cross into
    # another file without breaking the one-definition rule, so they stay with their loading.
    "classifier/src/FastInference.cpp": "the one -march=native translation unit (Eigen renamed)",
}


def sources():
    for m in MODULES:
        for p in sorted((ROOT / m).rglob("*")):
            if p.suffix in (".cpp", ".h") and "build" not in p.parts:
                yield p


def functions(path):
    out = subprocess.run(
        ["ctags", "--output-format=json", "--fields=+ne", "--c++-kinds=f", "-o", "-", str(path)],
        check=True, capture_output=True, text=True).stdout
    for line in out.splitlines():
        tag = json.loads(line)
        if "end" in tag:
            scope = tag.get("scope", "")
            name = f"{scope}::{tag['name']}" if scope else tag["name"]
            yield name, tag["line"], tag["end"] - tag["line"] + 1


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--all", action="store_true", help="every function, longest first")
    args = parser.parse_args()
    long_files, long_functions, every = [], [], []
    for path in sources():
        rel = str(path.relative_to(ROOT))
        lines = sum(1 for _ in path.open(encoding="utf-8"))
        if lines > FILE_LIMIT:
            long_files.append((lines, rel))
        for name, line, length in functions(path):
            every.append((length, f"{rel}:{line}", name))
            if length > FUNCTION_LIMIT:
                long_functions.append((length, f"{rel}:{line}", name))
    if args.all:
        for length, where, name in sorted(every, reverse=True):
            print(f"{length:5d}  {where}  {name}")
        return 0
    over = False
    print(f"files over {FILE_LIMIT} lines:")
    for lines, rel in sorted(long_files, reverse=True):
        why = ALLOWED.get(rel)
        over |= why is None
        print(f"  {lines:5d}  {rel}" + (f"  (allowed: {why})" if why else ""))
    print(f"functions over {FUNCTION_LIMIT} lines:")
    for length, where, name in sorted(long_functions, reverse=True):
        rel = where.split(":")[0]
        why = ALLOWED.get(rel)
        over |= why is None
        print(f"  {length:5d}  {where}  {name}" + (f"  (allowed: {why})" if why else ""))
    return 1 if over else 0


if __name__ == "__main__":
    sys.exit(main())
