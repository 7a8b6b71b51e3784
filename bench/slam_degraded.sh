#!/usr/bin/env bash
# The SLAM benchmark on degraded copies of both real logs (bench/degrade_log.py), with `slam build`'s defaults:
# one `hybridnav bench slam --quick` record per copy in results/slam/degraded/, then results/slam/degraded.md.
# Usage: bash bench/slam_degraded.sh [SHARED_BENCH_SLAM_DIR]   (default: ../shared/bench/slam)
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
data=${1:-$here/../shared/bench/slam}
bin=$here/.venv/bin
out=$here/results/slam/degraded
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$out"
declare -A variants=(
  [odometry_scale_5pct]="--scale 0.05"
  [odometry_turn_3.5deg_per_m]="--turn-deg-per-m 3.5"
  [odometry_scale_5pct_turn_5deg_per_m]="--scale 0.05 --turn-deg-per-m 5"
  [range_noise_2cm]="--noise-m 0.02"
  [half_beams]="--beam-stride 2"
  [range_3.5m]="--max-range-m 3.5"
)
for log in intel fr079; do
  src=$data/$log/$( [ "$log" = intel ] && echo intel.log.tar.xz || echo fr079-complete.log.tar.xz )
  for name in "${!variants[@]}"; do
    # shellcheck disable=SC2086
    "$bin/python" "$here/bench/degrade_log.py" "$src" "$work/$log-$name.log" ${variants[$name]} --seed 0
    "$bin/hybridnav" bench slam --quick --log "$work/$log-$name.log" --relations "$data/$log/relations" \
      --out "$out/$log-$name.json" > /dev/null
    rm -f "$work/$log-$name.log"
  done
done
"$bin/python" "$here/bench/report_slam_degraded.py" "$out" > "$here/results/slam/degraded.md"
