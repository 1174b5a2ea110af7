#!/bin/bash
# Do sweep workers advance as fast as plain runs? The same two runs (the 175-grain bed of
# assets/scenes/partial.toml, 30 Hz, dF = 1 and 1.5 kN, 30 cycles), first as a two-worker
# `tigrain sweep`, then as two `tigrain run` processes side by side; prints each run's
# loading speed (the last progress line) and wall time. Two cores, otherwise idle.
#
#   bash benchmarks/sweep_vs_runs.sh [OUT]      (default OUT: runs/sweep-vs-runs)
#
# Its numbers: docs/performance.md, 'Recorded runs and sweeps'.
set -euo pipefail
OUT=${1:-runs/sweep-vs-runs}
mkdir -p "$OUT/plain"
ROOT=$(pwd)
cat > "$OUT/two.toml" <<TOML
name = "two"
scene = "$ROOT/assets/scenes/partial.toml"
[set]
"load.frequency" = 30.0
"load.cycles" = 30
[grid]
"load.dF" = [1000.0, 1500.0]
TOML
/usr/bin/time -f "sweep: %e s wall" tigrain sweep "$OUT/two.toml" -o "$OUT/sweep" --workers 2 \
    > "$OUT/sweep.log" 2>&1
for dF in 1000 1500; do
  tigrain run assets/scenes/partial.toml --set load.frequency=30 --set load.dF=$dF \
      --cycles 30 -o "$OUT/plain/dF$dF.rrd" > "$OUT/plain/dF$dF.log" 2>&1 &
done
wait
for f in "$OUT"/sweep/dF*.log "$OUT"/plain/dF*.log; do
  echo "$f: $(grep '\[loading\]' "$f" | tail -1 | sed 's/.*s, \([0-9,]* steps\/s\).*/\1 (loading, last report)/')"
done
tail -1 "$OUT/sweep.log"
grep -h "time taken" "$OUT"/plain/dF*.log | sed 's/^/plain run: /'
