"""Write a degraded copy of a CARMEN log (FLASER + ODOM lines), as a worse robot would have recorded the same drive:
odometry from a wheel radius that is off, a wheel base that turns the robot more than it says, noisier ranges,
fewer beams, a shorter-sighted laser. Every other line is copied as it is. The odometry is degraded increment by
increment over the log's odometry stream (ODOM lines and the FLASER lines' odometry, in file order), so the copy
drifts as such a robot's would.

Usage:
  python bench/degrade_log.py IN.log OUT.log [--scale 0.05] [--turn-deg-per-m 3.5] [--noise-m 0.02]
                              [--beam-stride 2] [--max-range-m 3.5] [--seed 0]

--scale: the odometry's distances are (1 + scale) times the true ones (a wheel radius off by that share);
--turn-deg-per-m: every metre the odometry reports, it turns this much more (a wheel base that is off);
--noise-m: Gaussian noise on every range that returned (m); --beam-stride K: every K-th beam is kept;
--max-range-m: readings beyond it become "no return" (81.91 m, the SICK's)."""

from __future__ import annotations

import argparse
import math
import pathlib
import sys

import numpy as np

from hybridnav.slam.logs import _open_text as open_text

NO_RETURN_M = 81.91


class OdometryDegrader:
    """The odometry stream again, each increment (in the previous pose's frame) stretched by ``1 + scale`` and
    turned ``turn_rad_per_m`` more per metre."""

    def __init__(self, scale: float, turn_rad_per_m: float) -> None:
        self.scale = scale
        self.turn = turn_rad_per_m
        self.last_in: tuple[float, float, float] | None = None
        self.out = (0.0, 0.0, 0.0)

    def __call__(self, x: float, y: float, th: float) -> tuple[float, float, float]:
        if self.last_in is None:
            self.last_in = (x, y, th)
            self.out = (x, y, th)
            return self.out
        x0, y0, th0 = self.last_in
        c, s = math.cos(th0), math.sin(th0)
        dx, dy = c * (x - x0) + s * (y - y0), -s * (x - x0) + c * (y - y0)
        dth = math.remainder(th - th0, 2 * math.pi)
        dist = math.hypot(dx, dy)
        dx, dy = dx * (1 + self.scale), dy * (1 + self.scale)
        dth += self.turn * dist * (1 + self.scale)
        ox, oy, oth = self.out
        c, s = math.cos(oth), math.sin(oth)
        self.out = (ox + c * dx - s * dy, oy + s * dx + c * dy, math.remainder(oth + dth, 2 * math.pi))
        self.last_in = (x, y, th)
        return self.out


def degrade(src: pathlib.Path, dst: pathlib.Path, args: argparse.Namespace) -> dict[str, int]:
    rng = np.random.default_rng(args.seed)
    odo = OdometryDegrader(args.scale, math.radians(args.turn_deg_per_m))
    counts = {"flaser": 0, "odom": 0, "other": 0}
    tmp = dst.with_name(dst.name + ".tmp")
    with open_text(src) as f, open(tmp, "w") as out:
        for line in f:
            parts = line.split()
            if parts and parts[0] == "ODOM" and len(parts) >= 4:
                x, y, th = odo(float(parts[1]), float(parts[2]), float(parts[3]))
                parts[1:4] = [f"{x:.6f}", f"{y:.6f}", f"{th:.6f}"]
                out.write(" ".join(parts) + "\n")
                counts["odom"] += 1
            elif parts and parts[0] == "FLASER":
                n = int(parts[1])
                r = np.array(parts[2 : 2 + n], float)
                rest = parts[2 + n :]
                ret = r < NO_RETURN_M - 0.5
                if args.noise_m > 0:
                    r[ret] = np.maximum(r[ret] + rng.normal(0.0, args.noise_m, int(ret.sum())), 0.01)
                if args.max_range_m > 0:
                    r[r > args.max_range_m] = NO_RETURN_M
                r = r[:: args.beam_stride]
                x, y, th = odo(float(rest[3]), float(rest[4]), float(rest[5]))
                pose = [f"{x:.6f}", f"{y:.6f}", f"{th:.6f}"]
                ranges = [f"{v:.3f}" for v in r]
                out.write(" ".join(["FLASER", str(len(r)), *ranges, *pose, *pose, *rest[6:]]) + "\n")
                counts["flaser"] += 1
            else:
                out.write(line)
                counts["other"] += 1
    tmp.replace(dst)
    return counts


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("src", type=pathlib.Path)
    p.add_argument("dst", type=pathlib.Path)
    p.add_argument("--scale", type=float, default=0.0)
    p.add_argument("--turn-deg-per-m", type=float, default=0.0)
    p.add_argument("--noise-m", type=float, default=0.0)
    p.add_argument("--beam-stride", type=int, default=1)
    p.add_argument("--max-range-m", type=float, default=0.0)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if args.beam_stride < 1 or args.noise_m < 0 or not math.isfinite(args.scale):
        print("degrade_log: --beam-stride must be >= 1, --noise-m >= 0, --scale finite", file=sys.stderr)
        return 2
    if not args.src.is_file():
        print(f"degrade_log: {args.src}: no such file", file=sys.stderr)
        return 2
    counts = degrade(args.src, args.dst, args)
    print(f"degrade_log: {args.dst}: {counts['flaser']} scans, {counts['odom']} odometry lines", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
