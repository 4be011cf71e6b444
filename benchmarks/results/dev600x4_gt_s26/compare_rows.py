"""Rows of this run (session 26, main 912458b + tests, machine F) against session 24's dev-600 x 4 ground-truth rows
(main 8117c1f, machine F): python compare_rows.py [-v] (from this folder)."""
import csv
import sys
from math import comb
from pathlib import Path

HERE = Path(__file__).resolve().parent
def load(p):
    return {(r["scenario"], r["planner"]): r for r in csv.DictReader(open(p))}
new = load(HERE / "results.csv")
old = load(HERE.parent / "dev600x4_gt_s24" / "results.csv")
pass
def mcnemar(b, c):
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    return min(1.0, 2 * sum(comb(n, i) for i in range(k + 1)) / 2**n)
for pl in ("hybrid", "rbfn-only", "mpc-only", "frenetix"):
    keys = [k for k in new if k[1] == pl and k in old]
    same_out = sum(new[k]["outcome"] == old[k]["outcome"] for k in keys)
    same_all = sum(all(new[k][c] == old[k][c] for c in ("outcome", "steps", "fallbacks", "feasible")) for k in keys)
    cn = sum(new[k]["outcome"] == "collision" for k in keys)
    co = sum(old[k]["outcome"] == "collision" for k in keys)
    b = sum(new[k]["outcome"] == "collision" and old[k]["outcome"] != "collision" for k in keys)
    c = sum(new[k]["outcome"] != "collision" and old[k]["outcome"] == "collision" for k in keys)
    sn = sum(new[k]["outcome"] == "success" for k in keys)
    so = sum(old[k]["outcome"] == "success" for k in keys)
    print(f"{pl}: {len(keys)} rows, same outcome {same_out}, same outcome+steps+fallbacks+feasible {same_all}; "
          f"collisions new {cn} old {co} (new-only {b}, old-only {c}, p={mcnemar(b, c):.2g}); "
          f"success new {sn} old {so}")
    if "-v" in sys.argv:
        for k in keys:
            if new[k]["outcome"] != old[k]["outcome"]:
                print("    ", k[0], old[k]["outcome"], "->", new[k]["outcome"], new[k]["detail"][:80])
