#!/usr/bin/env bash
# Every benchmark with its default settings; each writes its results file (with the command
# that produced it) under bench/results/ or bench/.  Long: about an hour on 2 cores
# (mismatch suite ~25 min, one-hour LCO false-alarm run, 60 s real-time run).
# Run on a quiet machine: the real-time and speed figures are measured, not simulated.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
for b in bench_plant bench_simtime bench_realtime recorder_throughput bench_response \
         bench_ident_accuracy bench_analyze_speed bench_lco bench_mismatch bench_mismatch_scaling \
         bench_mismatch_stall bench_live_view; do
  echo "== bench/$b.py"
  python "bench/$b.py"
done
echo "== bench/bench_mismatch.py --compound"
python bench/bench_mismatch.py --compound
