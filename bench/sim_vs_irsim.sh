#!/usr/bin/env bash
# Times IR-SIM (../shared/bench/peer_irsim.sh) and `hybridnav bench sim` in the same session on this machine,
# then writes bench/results/sim.json (all records + the peer's) and bench/results/sim.md (the ratios).
# Usage: bench/sim_vs_irsim.sh [peer_steps]
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
peer_script="$repo/../shared/bench/peer_irsim.sh"
[ -f "$peer_script" ] || { echo "need $peer_script (the shared/ folder beside the repo)" >&2; exit 2; }
out="$repo/bench/results"
mkdir -p "$out"
steps=${1:-3000}
echo "timing IR-SIM ($steps steps)..." >&2
peer_json=$(bash "$peer_script" "$steps" | tail -n 1)
echo "$peer_json" >&2
echo "timing hybridnav..." >&2
"$repo/.venv/bin/hybridnav" bench sim --out "$out/sim_hybridnav.json"
"$repo/.venv/bin/python" "$repo/bench/report_sim.py" "$out/sim_hybridnav.json" "$peer_json" "$out"
