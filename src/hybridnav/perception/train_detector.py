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

from hybridnav.perception.postprocess import ANCHORS, postprocess
from hybridnav.perception.yolo import YoloLoss, YoloV7Tiny, decode, export_onnx, fit_anchors


@dataclass(frozen=True)
class DetectTrainConfig:
    epochs: int = 30
    batch_size: int = 32
    learning_rate: float = 2e-3
    width: float = 0.25
    seed: int = 0
    classes: int = 2
    conf_threshold: float = 0.05
    #: "fit": k-means anchors from the training boxes (:func:`fit_anchors`); "coco": YOLOv7's published ones
    anchors: str = "fit"
    #: evaluate, keep and ship an exponential moving average of the weights (YOLOv5/v7 do); its decay per update
    ema: bool = True
    ema_decay: float = 0.999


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
    """mAP@0.5 (COCOeval), median target-centre column error (px) and recall of the best box, of a PyTorch model."""
    model.eval()
    anchors = torch.as_tensor(model.anchors)
    dets: list[np.ndarray] = []
    with torch.no_grad():
        for s in range(0, len(imgs), 64):
            dets += postprocess(decode(model(to_tensor(imgs[s : s + 64])), anchors).numpy(), conf_threshold)
    return detection_metrics(labels, dets, imgs.shape[2], imgs.shape[1], model.classes)


def evaluate_onnx(path: str | pathlib.Path, data: str | pathlib.Path, split: str = "val") -> dict[str, float]:
    """The same metrics for an ONNX model run through :class:`OnnxDetector` (letterbox included) on a split."""
    from hybridnav.perception.onnx_detector import OnnxDetector

    imgs, labels = load_split(data, split)
    det = OnnxDetector(path, conf_threshold=0.05)
    dets = [det.raw_detections(im) for im in imgs]
    classes = max([int(lab[:, 0].max()) + 1 for lab in labels if len(lab)] + [1])
    return {**detection_metrics(labels, dets, imgs.shape[2], imgs.shape[1], classes), "frames": float(len(imgs))}


def detection_metrics(
    labels: list[np.ndarray], dets: list[np.ndarray], w: int, h: int, classes: int
) -> dict[str, float]:
    """mAP@0.5 by pycocotools' COCOeval of per-image detections (K, 6: x0, y0, x1, y1, score, class in pixels)
    against YOLO labels; the median |centre column error| (px) of the best box per labelled target; the share
    of labelled targets in frames with any detection ("found")."""
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    gt: dict[str, Any] = {"images": [], "annotations": [], "categories": [{"id": c} for c in range(classes)]}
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
                best = d[int(np.argmax(d[:, 4]))]
                errs.append(abs(float(best[0] + best[2]) / 2 - cx * w))
        for x0, y0, x1, y1, sc, c in np.asarray(d).tolist():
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


def load_detector(path: str | pathlib.Path) -> YoloV7Tiny:
    """The model of a ``detector.pt`` checkpoint written by :func:`train_detector`, in eval mode."""
    path = pathlib.Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no detector checkpoint at {path}; train one with `hybridnav detect train`")
    ck = torch.load(path, weights_only=False)
    cfg = ck["config"]
    model = YoloV7Tiny(classes=cfg["classes"], width=cfg["width"], anchors=ck.get("anchors", ANCHORS))
    model.load_state_dict(ck["state_dict"])
    return model.eval()


class ModelEma:
    """An exponential moving average of a model's weights and buffers (as YOLOv5/v7 evaluate and ship), with the
    decay ramped up over the first updates: ``d = decay * (1 - exp(-updates / ramp))``."""

    def __init__(self, model: YoloV7Tiny, decay: float = 0.999, ramp: float = 500.0) -> None:
        import copy

        self.model = copy.deepcopy(model).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.decay, self.ramp, self.updates = decay, ramp, 0

    @torch.no_grad()  # type: ignore[untyped-decorator]
    def update(self, model: YoloV7Tiny) -> None:
        self.updates += 1
        d = self.decay * (1.0 - float(np.exp(-self.updates / self.ramp)))
        src = model.state_dict()
        for k, v in self.model.state_dict().items():
            if v.dtype.is_floating_point:
                v.mul_(d).add_(src[k].detach(), alpha=1.0 - d)
            else:
                v.copy_(src[k])


def _save_atomic(obj: Any, path: pathlib.Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def _resume_state(last_path: pathlib.Path, cfg: DetectTrainConfig) -> dict[str, Any]:
    """The training state ``last_path`` holds (written by :func:`train_detector` itself), for ``cfg`` alone."""
    if not last_path.exists():
        raise FileNotFoundError(f"nothing to resume: no {last_path}; start without --resume")
    state: dict[str, Any] = torch.load(last_path, weights_only=False)
    if state["config"] != asdict(cfg):
        changed = sorted(k for k, v in asdict(cfg).items() if state["config"].get(k) != v)
        raise ValueError(f"--resume with a different configuration ({', '.join(changed)}); use the same flags")
    return state


def _anchors(cfg: DetectTrainConfig, labels: list[np.ndarray], h: int, w: int, rng: np.random.Generator) -> Any:
    """The anchors (w, h px per stride): k-means of the training boxes (``fit``) or YOLOv7's (``coco``)."""
    if cfg.anchors == "fit":
        wh = np.concatenate([lab[:, 3:5] * (w, h) for lab in labels if len(lab)] or [np.zeros((0, 2))])
        return fit_anchors(wh, rng=rng)
    if cfg.anchors == "coco":
        return ANCHORS
    raise ValueError(f"anchors must be 'fit' or 'coco', got {cfg.anchors!r}")


def _train_epoch(
    model: Any, loss_fn: Any, opt: Any, sched: Any, ema: Any, images: np.ndarray, labels: list[np.ndarray],
    batch_size: int, rng: np.random.Generator,
) -> float:  # fmt: skip
    """One pass over the training images in a random order (half of each batch flipped left-right); the mean
    batch loss."""
    model.train()
    h, w = images.shape[1:3]
    perm = rng.permutation(len(images))
    total = 0.0
    for s in range(0, len(perm), batch_size):
        idx = perm[s : s + batch_size]
        flip = rng.random(len(idx)) < 0.5
        batch = images[idx].copy()
        batch[flip] = batch[flip][:, :, ::-1]
        loss, _ = loss_fn(model(to_tensor(batch)), targets_for(labels, idx, h, w, flip))
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if ema is not None:
            ema.update(model)
        total += float(loss.detach())
    return total / max(1, len(perm) // batch_size)


def _checkpoint(
    parts: dict[str, Any], rng: np.random.Generator, history: list[dict[str, Any]], best: float, epoch: int,
    cfg: DetectTrainConfig, anchors: Any,
) -> dict[str, Any]:  # fmt: skip
    """Everything a resumed training needs after ``epoch`` epochs: the model, its EMA, the optimizer and the
    schedule (``parts``), both random states, the history and the best mAP."""
    ema = parts["ema"]
    return {
        "model": parts["model"].state_dict(),
        "ema": ema.model.state_dict() if ema is not None else None,
        "ema_updates": ema.updates if ema is not None else 0,
        "optimizer": parts["optimizer"].state_dict(),
        "scheduler": parts["scheduler"].state_dict(),
        "rng": rng.bit_generator.state,
        "torch_rng": torch.get_rng_state(),
        "history": history,
        "best": best,
        "epoch": epoch,
        "config": asdict(cfg),
        "anchors": anchors,
    }


def train_detector(
    data: str | pathlib.Path,
    out: str | pathlib.Path,
    cfg: DetectTrainConfig | None = None,
    progress: bool = True,
    resume: bool = False,
) -> dict[str, Any]:
    """Train, evaluating (the EMA weights, when ``cfg.ema``) every epoch; writes ``out``/detector.pt (best mAP),
    ``last.pt`` (everything needed to resume, each epoch), the best epoch's ``detector.onnx`` (decoding included,
    for :class:`OnnxDetector`) and train.json, all atomically. ``resume``: continue from ``out``/last.pt."""
    cfg = cfg or DetectTrainConfig()
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    last_path = out / "last.pt"
    state = _resume_state(last_path, cfg) if resume else None
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    tr_x, tr_y = load_split(data, "train")
    va_x, va_y = load_split(data, "val")
    h, w = tr_x.shape[1:3]
    anchors: Any = state["anchors"] if state is not None else _anchors(cfg, tr_y, h, w, rng)
    if progress:
        print(f"anchors (w, h px) per stride 8/16/32: {anchors}", file=sys.stderr)
    model = YoloV7Tiny(classes=cfg.classes, width=cfg.width, anchors=anchors)
    loss_fn = YoloLoss(model)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.learning_rate, weight_decay=5e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, cfg.learning_rate, total_steps=cfg.epochs * (-(-len(tr_x) // cfg.batch_size))
    )
    ema = ModelEma(model, cfg.ema_decay) if cfg.ema else None
    history: list[dict[str, Any]] = []
    best = -1.0
    start = 0
    if state is not None:
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
        if ema is not None:
            ema.model.load_state_dict(state["ema"])
            ema.updates = state["ema_updates"]
        history, best, start = state["history"], state["best"], state["epoch"]
    t0 = time.perf_counter() - (history[-1]["wall_s"] if history else 0.0)
    for epoch in range(start, cfg.epochs):
        t_ep = time.perf_counter()
        loss = _train_epoch(model, loss_fn, opt, sched, ema, tr_x, tr_y, cfg.batch_size, rng)
        imgs_per_s = len(tr_x) / (time.perf_counter() - t_ep)
        final = ema.model if ema is not None else model
        ev = evaluate_detector(final, va_x, va_y, cfg.conf_threshold)
        rec = {"epoch": epoch + 1, "loss": loss, **ev}
        rec["wall_s"] = time.perf_counter() - t0
        rec["images_per_s"] = imgs_per_s
        history.append(rec)
        if progress:
            eta = rec["wall_s"] / (epoch + 1) * (cfg.epochs - epoch - 1)
            print(
                f"epoch {epoch + 1}/{cfg.epochs}  loss {rec['loss']:.3f}  mAP@0.5 {ev['map50']:.3f}  centre error "
                f"{ev['center_error_px_median']:.2f} px  found {ev['found']:.2f}  {imgs_per_s:.0f} images/s  "
                f"ETA {eta / 60:.1f} min",
                file=sys.stderr,
            )
        if ev["map50"] > best:
            best = ev["map50"]
            ck = {"state_dict": final.state_dict(), "config": asdict(cfg), "eval": ev, "epoch": epoch + 1}
            _save_atomic({**ck, "anchors": anchors}, out / "detector.pt")
        parts = {"model": model, "ema": ema, "optimizer": opt, "scheduler": sched}
        _save_atomic(_checkpoint(parts, rng, history, best, epoch + 1, cfg, anchors), last_path)
    best_model = load_detector(out / "detector.pt")
    export_onnx(best_model, out / "detector.onnx", height=-(-h // 32) * 32, width=-(-w // 32) * 32)
    summary = {"config": asdict(cfg), "data": str(data), "anchors": anchors, "history": history, "best_map50": best}
    tmp = out / "train.json.tmp"
    tmp.write_text(json.dumps(summary, indent=1))
    os.replace(tmp, out / "train.json")
    return summary
