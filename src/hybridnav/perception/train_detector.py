"""``hybridnav detect train``: YOLO-v7-tiny on a ``hybridnav detect dataset`` folder, mAP@0.5 every epoch.

mAP is computed by pycocotools' COCOeval (the reference implementation) at IoU 0.5; the target-centre error is the
median distance (pixels) between each labelled target's centre column and the best detection's, as the navigator
uses only the centre column (Eq. 2). Frames are padded at the bottom to a multiple of 32 (120 -> 128 rows).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import pathlib
import sys
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch

from hybridnav.perception.yolo import YoloLoss, YoloV7Tiny, decode, postprocess


@dataclass(frozen=True)
class DetectTrainConfig:
    epochs: int = 30
    batch_size: int = 32
    learning_rate: float = 2e-3
    width: float = 0.25
    seed: int = 0
    classes: int = 2
    conf_threshold: float = 0.05


def load_split(root: str | pathlib.Path, split: str) -> tuple[np.ndarray, list[np.ndarray]]:
    """Images (N, H, W, 3) uint8 and labels [(k, 5): class, cx, cy, w, h normalized] of one split."""
    from PIL import Image

    root = pathlib.Path(root)
    files = sorted((root / "images" / split).glob("*.png"))
    if not files:
        raise FileNotFoundError(f"no images in {root / 'images' / split}; make one with `hybridnav detect dataset`")
    imgs = np.stack([np.asarray(Image.open(f).convert("RGB")) for f in files])
    labels = []
    for f in files:
        text = (root / "labels" / split / (f.stem + ".txt")).read_text().split()
        labels.append(np.array(text, dtype=np.float64).reshape(-1, 5))
    return imgs, labels


def to_tensor(imgs: np.ndarray) -> torch.Tensor:
    """(N, 3, H', W) float in [0, 1], padded at the bottom with grey to a multiple of 32 rows."""
    n, h, w, _ = imgs.shape
    hp = -(-h // 32) * 32
    wp = -(-w // 32) * 32
    out = np.full((n, hp, wp, 3), 114, dtype=np.uint8)
    out[:, :h, :w] = imgs
    return torch.from_numpy(out).permute(0, 3, 1, 2).float() / 255.0


def targets_for(labels: list[np.ndarray], idx: np.ndarray, h: int, w: int, flip: np.ndarray) -> torch.Tensor:
    rows = []
    for j, i in enumerate(idx):
        for c, cx, cy, bw, bh in labels[i]:
            x = (1.0 - cx) if flip[j] else cx
            rows.append([j, c, x * w, cy * h, bw * w, bh * h])
    return torch.tensor(rows, dtype=torch.float32).reshape(-1, 6)


def evaluate_detector(
    model: YoloV7Tiny, imgs: np.ndarray, labels: list[np.ndarray], conf_threshold: float = 0.05
) -> dict[str, float]:
    """mAP@0.5 (COCOeval), median target-centre column error (px) and recall of the best box."""
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    model.eval()
    anchors = torch.as_tensor(model.anchors)
    h, w = imgs.shape[1:3]
    dets: list[torch.Tensor] = []
    with torch.no_grad():
        for s in range(0, len(imgs), 64):
            dets += postprocess(decode(model(to_tensor(imgs[s : s + 64])), anchors), conf_threshold)
    gt: dict[str, Any] = {"images": [], "annotations": [], "categories": [{"id": c} for c in range(model.classes)]}
    res = []
    errs = []
    for i, (lab, d) in enumerate(zip(labels, dets, strict=True)):
        gt["images"].append({"id": i, "width": w, "height": h})
        for c, cx, cy, bw, bh in lab:
            gt["annotations"].append(
                {
                    "id": len(gt["annotations"]) + 1,
                    "image_id": i,
                    "category_id": int(c),
                    "bbox": [(cx - bw / 2) * w, (cy - bh / 2) * h, bw * w, bh * h],
                    "area": bw * w * bh * h,
                    "iscrowd": 0,
                }
            )
            if len(d):
                best = d[int(torch.argmax(d[:, 4]))]
                errs.append(abs(float(best[0] + best[2]) / 2 - cx * w))
        for x0, y0, x1, y1, sc, c in d.tolist():
            res.append({"image_id": i, "category_id": int(c), "bbox": [x0, y0, x1 - x0, y1 - y0], "score": sc})
    n_targets = len(gt["annotations"])
    if not res or not n_targets:
        return {"map50": 0.0, "center_error_px_median": float("inf"), "found": 0.0}
    with contextlib.redirect_stdout(io.StringIO()):  # pycocotools prints its tables
        coco = COCO()
        coco.dataset = gt
        coco.createIndex()
        ev = COCOeval(coco, coco.loadRes(res), "bbox")
        ev.params.iouThrs = np.array([0.5])
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    return {
        "map50": float(ev.stats[0]),
        "center_error_px_median": float(np.median(errs)) if errs else float("inf"),
        "found": len(errs) / n_targets,
    }


def train_detector(
    data: str | pathlib.Path, out: str | pathlib.Path, cfg: DetectTrainConfig | None = None, progress: bool = True
) -> dict[str, Any]:
    """Train, evaluating every epoch; writes ``out``/detector.pt (best mAP, atomically) and train.json."""
    cfg = cfg or DetectTrainConfig()
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    tr_x, tr_y = load_split(data, "train")
    va_x, va_y = load_split(data, "val")
    model = YoloV7Tiny(classes=cfg.classes, width=cfg.width)
    loss_fn = YoloLoss(model)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.learning_rate, weight_decay=5e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, cfg.learning_rate, total_steps=cfg.epochs * (-(-len(tr_x) // cfg.batch_size))
    )
    h, w = tr_x.shape[1:3]
    history = []
    best = -1.0
    t0 = time.perf_counter()
    for epoch in range(cfg.epochs):
        model.train()
        perm = rng.permutation(len(tr_x))
        total = 0.0
        for s in range(0, len(perm), cfg.batch_size):
            idx = perm[s : s + cfg.batch_size]
            flip = rng.random(len(idx)) < 0.5
            batch = tr_x[idx].copy()
            batch[flip] = batch[flip][:, :, ::-1]
            loss, _ = loss_fn(model(to_tensor(batch)), targets_for(tr_y, idx, h, w, flip))
            opt.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
            sched.step()
            total += float(loss.detach())
        ev = evaluate_detector(model, va_x, va_y, cfg.conf_threshold)
        rec = {"epoch": epoch + 1, "loss": total / max(1, len(perm) // cfg.batch_size), **ev}
        rec["wall_s"] = time.perf_counter() - t0
        history.append(rec)
        if progress:
            eta = rec["wall_s"] / (epoch + 1) * (cfg.epochs - epoch - 1)
            print(
                f"epoch {epoch + 1}/{cfg.epochs}  loss {rec['loss']:.3f}  mAP@0.5 {ev['map50']:.3f}  centre error "
                f"{ev['center_error_px_median']:.2f} px  found {ev['found']:.2f}  ETA {eta / 60:.1f} min",
                file=sys.stderr,
            )
        if ev["map50"] > best:
            best = ev["map50"]
            tmp = out / "detector.pt.tmp"
            torch.save({"state_dict": model.state_dict(), "config": asdict(cfg), "eval": ev, "epoch": epoch + 1}, tmp)
            os.replace(tmp, out / "detector.pt")
    summary = {"config": asdict(cfg), "data": str(data), "history": history, "best_map50": best}
    (out / "train.json").write_text(json.dumps(summary, indent=1))
    return summary
