"""Write a store floor plan in ROS map_server format (PGM + YAML), for trying the navigators on a map of the size
and clutter of a real shop: 15 m x 14 m at 0.05 m/px, outer walls, six rows of shelving with
1.3-1.6 m aisles and cross aisles, checkout counters, square pillars, and a stock room behind a door.

Usage: python bench/make_store_map.py [OUT_DIR]   (default: bench/maps) -> store.pgm, store.yaml
"""

from __future__ import annotations

import pathlib
import sys

import numpy as np

RES = 0.05  # m per pixel
W_M, H_M = 15.0, 14.0


def store_occupancy() -> np.ndarray:
    """Occupied cells (rows from the bottom, y up) of the store plan."""
    h, w = round(H_M / RES), round(W_M / RES)
    occ = np.zeros((h, w), dtype=bool)

    def block(x0: float, y0: float, x1: float, y1: float) -> None:
        occ[round(y0 / RES) : round(y1 / RES), round(x0 / RES) : round(x1 / RES)] = True

    t = 0.15  # wall thickness
    block(0, 0, W_M, t)  # front wall (the entrance doors closed: the map ends there)
    block(0, H_M - t, W_M, H_M)
    block(0, 0, t, H_M)
    block(W_M - t, 0, W_M, H_M)
    # shelving: six rows of shelves 0.6 m deep from x 1.5 to 11.5, broken by a cross aisle at x 6.0-7.4
    for k in range(6):
        y = 4.0 + 1.55 * k
        block(1.5, y, 6.0, y + 0.6)
        block(7.4, y, 11.5, y + 0.6)
    # wall shelves along the left wall
    block(t, 3.5, t + 0.5, 12.5)
    # checkout counters near the entrance
    for x in (2.0, 3.6, 5.2, 10.0, 11.6):
        block(x, 1.6, x + 0.5, 2.8)
    # pillars
    for x, y in ((6.6, 6.5), (6.6, 10.2), (12.6, 6.0)):
        block(x - 0.15, y - 0.15, x + 0.15, y + 0.15)
    # stock room in the back right corner: a wall with a 1 m door
    block(12.2, 9.5, W_M, 9.65)
    occ[round(9.5 / RES) : round(9.65 / RES), round(13.0 / RES) : round(14.0 / RES)] = False
    block(12.2, 9.5, 12.35, H_M)
    # crates in the stock room
    block(13.2, 11.5, 14.3, 12.3)
    return occ


def write_store_map(out: pathlib.Path) -> tuple[pathlib.Path, pathlib.Path]:
    out.mkdir(parents=True, exist_ok=True)
    occ = store_occupancy()
    img = np.where(occ, 0, 254).astype(np.uint8)[::-1]  # PGM rows run from the top
    pgm = out / "store.pgm"
    pgm.write_bytes(f"P5\n# hybridnav store plan\n{img.shape[1]} {img.shape[0]}\n255\n".encode() + img.tobytes())
    yml = out / "store.yaml"
    yml.write_text(
        "image: store.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    return pgm, yml


if __name__ == "__main__":
    dest = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else pathlib.Path(__file__).resolve().parent / "maps"
    for p in write_store_map(dest):
        print(f"wrote {p}")
