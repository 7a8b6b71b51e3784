"""Turn `hybridnav bench sim` records and the IR-SIM peer line into sim.json and a markdown table of ratios."""

from __future__ import annotations

import json
import pathlib
import platform
import sys
import time


def main(ours_path: str, peer_line: str, out_dir: str) -> None:
    ours = json.loads(pathlib.Path(ours_path).read_text())
    peer = json.loads(peer_line)
    peer_sps = float(peer["steps_per_s"])
    out = pathlib.Path(out_dir)
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    rows = [
        "| case | map | n_envs | beams | frames | robot-steps/s | x IR-SIM |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in ours:
        if "steps_per_s" in r:
            rows.append(
                f"| {r['case']} | {r['map']} | {r['n_envs']} | {r['beams']} | {r['frames']} | "
                f"{r['steps_per_s']:,.0f} | {r['steps_per_s'] / peer_sps:,.1f} |"
            )
    mem = [r for r in ours if r.get("case") == "memory"]
    lines = [
        f"Measured {stamp} on {platform.machine()} ({platform.processor() or 'cpu'}), same session as the peer.",
        "",
        f"IR-SIM {peer.get('simulator', 'ir-sim')}: {peer_sps:,.0f} steps/s on its robot_world "
        f"({peer.get('beams')} beams, rendering off, {peer.get('steps')} steps).",
        "",
        *rows,
        "",
    ]
    for m in mem:
        lines.append(
            f"Memory: vector env, N={m['n_envs']}, {m['beams']} beams: peak RSS {m['peak_rss_mb']:.0f} MB for the "
            f"whole process (of which the env's state and output arrays are {m['env_arrays_mb']:.1f} MB; the rest is "
            f"Python, numpy, numba and the compiled kernels: {m['rss_after_imports_mb']:.0f} MB after imports)."
        )
    md = "\n".join(lines) + "\n"
    (out / "sim.md").write_text(md)
    (out / "sim.json").write_text(json.dumps({"measured": stamp, "peer": peer, "hybridnav": ours}, indent=1))
    print(md)


if __name__ == "__main__":
    main(*sys.argv[1:4])
