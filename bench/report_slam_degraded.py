"""The markdown table of the degraded-log SLAM runs (bench/slam_degraded.sh's JSON records in the folder given)."""

from __future__ import annotations

import json
import pathlib
import sys


def main(folder: str) -> int:
    rows = []
    for f in sorted(pathlib.Path(folder).glob("*.json")):
        rec = json.loads(f.read_text())
        rec = rec[0] if isinstance(rec, list) else rec
        log, _, variant = f.stem.partition("-")
        rel = rec["relations"]
        rows.append((log, variant, rel["trans_mean_m"], rel["trans_std_m"], rel["rot_mean_deg"], rec["wall_s"],
                     rec["real_time_factor"], rec["loop_closures"]))  # fmt: skip
    print("| log | degraded copy | translation (m) | rotation (deg) | build | real time | loop closures |")
    print("|---|---|---|---|---|---|---|")
    for log, v, tm, ts, rd, w, rtf, loops in rows:
        print(f"| {log} | {v} | {tm:.4f} ± {ts:.4f} | {rd:.3f} | {w:.1f} s | {rtf:.0f}x | {loops} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
