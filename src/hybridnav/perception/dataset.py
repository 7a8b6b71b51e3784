"""A synthetic detection data set from the simulator's camera, in the YOLO txt format.

Each sample: a map (the paper's three and the shipped real ones), a target kind (red box or gold trophy), a start
pose drawn by the env and then turned towards the target with a random offset (so most frames show it, some do
not, some only partly at the image edge), the camera frame rendered by the simulator, then photometric jitter
(brightness, per-channel gain, noise) and distractor patches in target-like colours that are not the target. The
label is the simulator's exact pixel box of the target (class 0 = box, 1 = trophy), absent when it is not seen.

Layout: ``out/images/{train,val}/NNNNNN.png``, ``out/labels/{train,val}/NNNNNN.txt`` (``cls cx cy w h``,
normalized), ``out/data.yaml`` (paths, class names), ``out/meta.json`` (seed, counts, maps).
"""

from __future__ import annotations

import json
import math
import pathlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hybridnav.envs.nav import NavEnv
from hybridnav.io import atomic_write_text

CLASSES = ("box", "trophy")
DEFAULT_MAPS = ("map1", "map2", "map3", "turtlebot3_world", "aws_small_house")


@dataclass(frozen=True)
class Sample:
    image: np.ndarray  # (H, W, 3) uint8
    #: (class, left, top, right, bottom) in pixels (inclusive), or None when the target is not in the frame
    box: tuple[int, int, int, int, int] | None
    map: str


def jitter(img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Brightness, per-channel gain and pixel noise, as lighting and sensors vary."""
    x = img.astype(np.float64)
    x = x * rng.uniform(0.6, 1.3) * rng.uniform(0.85, 1.15, size=3)
    x = x + rng.normal(0.0, rng.uniform(0.0, 8.0), size=x.shape)
    return np.clip(x, 0, 255).astype(np.uint8)


def add_distractors(img: np.ndarray, rng: np.random.Generator, avoid: tuple[int, int, int, int] | None) -> None:
    """Paint 0-2 patches in target-like colours (orange, dark red, pink, brown, yellow) away from the target box."""
    h, w = img.shape[:2]
    colours = [(230, 120, 40), (140, 40, 40), (230, 120, 160), (120, 70, 40), (220, 200, 60)]
    for _ in range(int(rng.integers(0, 3))):
        pw, ph = int(rng.integers(4, w // 5)), int(rng.integers(4, h // 4))
        x0, y0 = int(rng.integers(0, w - pw)), int(rng.integers(0, h - ph))
        if avoid is not None:
            left, top, right, bottom = avoid
            if x0 <= right + 2 and x0 + pw >= left - 2 and y0 <= bottom + 2 and y0 + ph >= top - 2:
                continue  # never cover the target: occlusion comes from the scene itself
        img[y0 : y0 + ph, x0 : x0 + pw] = colours[int(rng.integers(len(colours)))]


def sample(env_by_kind: dict[str, NavEnv], map_name: str, rng: np.random.Generator) -> Sample:
    """One rendered, jittered frame with its label."""
    kind = CLASSES[int(rng.integers(len(CLASSES)))]
    env = env_by_kind[kind]
    _, info = env.reset(seed=int(rng.integers(2**31)))
    x, y, _ = info["pose"]
    gx, gy = info["goal"]
    theta = math.atan2(gy - y, gx - x) + rng.uniform(-0.7, 0.7)
    _, info = env.reset(options={"start": (float(x), float(y), float(theta)), "goal": (float(gx), float(gy))})
    frame = np.ascontiguousarray(info["frame"])
    tb = info["target_bbox"]
    box = None if tb[0] < 0 else (CLASSES.index(kind), int(tb[0]), int(tb[1]), int(tb[2]), int(tb[3]))
    img = jitter(frame, rng)
    add_distractors(img, rng, None if box is None else box[1:])
    return Sample(img, box, map_name)


def yolo_label(box: tuple[int, int, int, int, int] | None, width: int, height: int) -> str:
    """The YOLO txt line (``cls cx cy w h``, normalized to the image) or "" for no target."""
    if box is None:
        return ""
    c, left, top, right, bottom = box
    bw, bh = right - left + 1, bottom - top + 1
    return f"{c} {(left + bw / 2) / width:.6f} {(top + bh / 2) / height:.6f} {bw / width:.6f} {bh / height:.6f}\n"


def make_dataset(
    out: str | pathlib.Path,
    n_train: int = 2000,
    n_val: int = 400,
    seed: int = 0,
    maps: Sequence[str] = DEFAULT_MAPS,
    progress: bool = True,
) -> dict[str, Any]:
    """Write the data set (see the module docstring); returns ``meta``."""
    from PIL import Image

    out = pathlib.Path(out)
    rng = np.random.default_rng(seed)
    envs = {m: {k: NavEnv(map=m, frames=True, target={"kind": k}, lidar={"beams": 8}) for k in CLASSES} for m in maps}
    counts: dict[str, dict[str, int]] = {}
    for split, n in (("train", n_train), ("val", n_val)):
        (out / "images" / split).mkdir(parents=True, exist_ok=True)
        (out / "labels" / split).mkdir(parents=True, exist_ok=True)
        seen = 0
        for i in range(n):
            m = maps[int(rng.integers(len(maps)))]
            s = sample(envs[m], m, rng)
            Image.fromarray(s.image).save(out / "images" / split / f"{i:06d}.png")
            h, w = s.image.shape[:2]
            (out / "labels" / split / f"{i:06d}.txt").write_text(yolo_label(s.box, w, h))
            seen += s.box is not None
            if progress and (i + 1) % 200 == 0:
                print(f"{split}: {i + 1}/{n} frames, target in {seen / (i + 1):.0%}", flush=True)
        counts[split] = {"frames": n, "with_target": seen}
    atomic_write_text(
        out / "data.yaml", f"path: {out.resolve()}\ntrain: images/train\nval: images/val\nnames: {list(CLASSES)}\n"
    )
    meta = {"seed": seed, "maps": list(maps), "classes": list(CLASSES), "counts": counts}
    atomic_write_text(out / "meta.json", json.dumps(meta, indent=1))  # last: the set is complete
    return meta
