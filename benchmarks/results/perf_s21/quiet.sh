#!/bin/bash
# quiet-machine before/after: /work/main (90e090d, before) vs /work/s21wt (after), alternating
OUT=/work/runs/s21_quiet
PY=/work/main/.venv/bin/python
F='leaked\|nanobind'
cd /work/main
uptime > $OUT/uptime_start.txt
for r in 1 2 3; do for t in /work/main /work/s21wt; do
  echo "== round $r $t" >> $OUT/cost.txt
  PYTHONPATH=$t $PY $t/benchmarks/bench_cost.py --repeats 101 2>&1 | grep -v "$F" >> $OUT/cost.txt
  echo "== round $r $t $(cat /proc/loadavg)" >> $OUT/risk.txt
  PYTHONPATH=$t $PY $t/benchmarks/bench_risk.py --wide-only --repeats 7 2>&1 | grep -v "$F" >> $OUT/risk.txt
  echo "== round $r $t $(cat /proc/loadavg)" >> $OUT/inference.txt
  PYTHONPATH=$t $PY $t/benchmarks/bench_primitives.py --ocp 0 --repeats 30 --sizes 1000,2000 2>&1 | grep -v "$F" >> $OUT/inference.txt
  echo "== round $r $t default threads" >> $OUT/inference.txt
  PYTHONPATH=$t $PY $t/benchmarks/bench_primitives.py --ocp 0 --repeats 30 --sizes 2000 --default-threads 2>&1 | grep -v "$F" >> $OUT/inference.txt
done; done
uptime > $OUT/uptime_end.txt
echo done > $OUT/done
