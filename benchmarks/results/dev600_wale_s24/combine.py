"""Combine this run's hybrid rows with the committed dev-600 WaleNet rows for the paired
table: python combine.py > combined.csv (from this folder). hybrid = this run (session 24),
hybrid-s20 and rbfn-only = session 20's rows (../dev600_wale_s20), mpc-only and frenetix = ../dev600_wale
(their code did not change)."""
import csv
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
rows = list(csv.DictReader(open(HERE / "results.csv")))
fields = list(rows[0].keys())
for r in csv.DictReader(open(HERE.parent / "dev600_wale_s20" / "results.csv")):
    if r["planner"] == "hybrid":
        r["planner"] = "hybrid-s20"
    rows.append(r)
rows += [r for r in csv.DictReader(open(HERE.parent / "dev600_wale" / "results.csv"))
         if r["planner"] in ("mpc-only", "frenetix")]
w = csv.DictWriter(sys.stdout, fieldnames=fields, extrasaction="ignore")
w.writeheader()
w.writerows(rows)
