#!/usr/bin/env python3
"""Compares two run directories of the same manifest (say, one from before a refactor and one
from after): checkpoint weights and Adam state byte for byte, every progress.csv row except
the wall-clock columns (time/*), results.json and league.json with each directory's own path
written the same way, and sim traces byte for byte.

    python3 scripts/compare-runs.py runs/before runs/after

Prints one line per file that differs and a summary; exits 1 when anything differs.
"""
import csv
import hashlib
import json
import pathlib
import sys

KEPT_TIME_COLUMNS = ("time/iterations", "time/total_timesteps")


def sha(path: pathlib.Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def progress_rows(path: pathlib.Path) -> list:
    with path.open() as f:
        return [
            {k: v for k, v in row.items() if not k.startswith("time/") or k in KEPT_TIME_COLUMNS}
            for row in csv.DictReader(f)
        ]


def json_with_paths(path: pathlib.Path, run_dir: pathlib.Path):
    return json.loads(path.read_text().replace(str(run_dir), "RUN"))


def same(a: pathlib.Path, b: pathlib.Path, rel: pathlib.Path, old: pathlib.Path, new: pathlib.Path):
    """True or False for the files compared, None for the others (logs, pictures, events)."""
    if a.suffix == ".safetensors" or a.name == "sim-trace.csv":
        return sha(a) == sha(b)
    if a.name == "progress.csv":
        return progress_rows(a) == progress_rows(b)
    if a.suffix == ".json" and "checkpoints" in rel.parts:
        x, y = json.loads(a.read_text()), json.loads(b.read_text())
        return (x.get("sha256"), x.get("iteration")) == (y.get("sha256"), y.get("iteration"))
    if a.name in ("results.json", "league.json", "race.json"):
        return json_with_paths(a, old) == json_with_paths(b, new)
    return None


def main() -> int:
    if len(sys.argv) != 3:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    old, new = (pathlib.Path(p).resolve() for p in sys.argv[1:])
    equal, differ = 0, 0
    for a in sorted(p for p in old.rglob("*") if p.is_file()):
        rel = a.relative_to(old)
        b = new / rel
        if not b.exists():
            if same(a, a, rel, old, old) is not None:
                print(f"only in {old}: {rel}")
                differ += 1
            continue
        verdict = same(a, b, rel, old, new)
        if verdict is True:
            equal += 1
        elif verdict is False:
            print(f"differs: {rel}")
            differ += 1
    print(f"{equal} files equal, {differ} differ")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
