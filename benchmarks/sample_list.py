"""Write a seeded, map-stratified sample of scenario file names from the development set's index.

Usage::

    .venv/bin/python benchmarks/sample_list.py ../shared/scenarios/dev.csv 200 \\
        --exclude ../shared/scenarios/quick-50.txt --seed 0 > benchmarks/lists/dev-200.txt

Round robin over the maps (each map's scenarios in a seeded order, maps in a seeded order), so
that large maps (ZAM_Tjunction holds 38 % of the set) do not dominate; scenarios named in
``--exclude`` are never drawn.
"""

from __future__ import annotations

import argparse
import csv
import sys

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("index", help="dev.csv")
    ap.add_argument("count", type=int)
    ap.add_argument("--exclude", default=None, help="a list file of names to leave out")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    try:
        with open(args.index, newline="") as fh:
            rows = list(csv.DictReader(fh))
        skip = set()
        if args.exclude:
            with open(args.exclude) as fh:
                skip = {line.strip() for line in fh if line.strip()}
    except OSError as exc:
        print(f"sample_list: {exc}", file=sys.stderr)
        return 2
    if rows and not {"filename", "map_name"} <= set(rows[0]):
        print(f"sample_list: {args.index} has no filename / map_name columns (not a dev.csv index)", file=sys.stderr)
        return 2
    rows = [r for r in rows if r["filename"] not in skip]
    if args.count <= 0 or args.count > len(rows):
        print(f"sample_list: count must lie in 1..{len(rows)}", file=sys.stderr)
        return 2
    rng = np.random.default_rng(args.seed)
    by_map: dict[str, list[str]] = {}
    for r in rows:
        by_map.setdefault(r["map_name"], []).append(r["filename"])
    maps = sorted(by_map)
    queues = [list(rng.permutation(sorted(by_map[m]))) for m in (maps[i] for i in rng.permutation(len(maps)))]
    picked: list[str] = []
    while len(picked) < args.count:
        for q in queues:
            if q and len(picked) < args.count:
                picked.append(str(q.pop()))
    print("\n".join(sorted(picked)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
