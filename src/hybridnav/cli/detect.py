"""Target detection: synthetic data sets, YOLO-v7-tiny training and evaluation."""

from __future__ import annotations

import json
from typing import Annotated, Any, Literal

from hybridnav.cli.shared import Command, Count, JsonOut, ManyMaps, Seeded, frozen, needing
from hybridnav.config import Range
from hybridnav.extras import need
from hybridnav.io import atomic_write_text


@frozen
class DatasetCmd(Seeded, ManyMaps):
    """Render a seeded train / val set with YOLO txt labels."""

    maps: tuple[str, ...] = ("map1", "map2", "map3", "turtlebot3_world", "aws_small_house")
    #: training frames
    train: Count = 2000
    #: validation frames
    val: Count = 400
    #: the data set folder
    out: str = "runs/detect_dataset"


@frozen
class DetectTrainCmd(Seeded):
    """Train YOLO-v7-tiny on a data set; mAP@0.5 (COCOeval) every epoch."""

    #: a `hybridnav detect dataset` folder
    data: str = "runs/detect_dataset"
    #: output folder (detector.pt, detector.onnx, train.json)
    out: str = "runs/detector"
    epochs: Count = 30
    batch_size: Count = 32
    #: channel width multiplier (1.0 = the published size)
    width: Annotated[float, Range(0.05, 4.0)] = 0.25
    #: peak learning rate (one-cycle schedule, AdamW)
    lr: Annotated[float, Range(0.0, 1.0, lo_open=True)] = 2e-3
    #: k-means anchors from the data, or YOLOv7's
    anchors: Literal["fit", "coco"] = "fit"
    #: keep the raw weights, not their moving average
    no_ema: bool = False
    #: continue from --out/last.pt (same flags)
    resume: bool = False


@frozen
class DetectEvalCmd(JsonOut):
    """mAP@0.5 (COCOeval) and centre error of an ONNX model on a data set split."""

    #: an ONNX model (default: the shipped one)
    model: str | None = None
    #: a `hybridnav detect dataset` folder
    data: str = "runs/detect_dataset"
    #: the split
    split: Literal["train", "val"] = "val"


def run_dataset(spec: DatasetCmd) -> int:
    from hybridnav.perception.dataset import make_dataset

    meta = make_dataset(spec.out, n_train=spec.train, n_val=spec.val, seed=spec.seed, maps=list(spec.maps))
    print(f"wrote {spec.out}: {json.dumps(meta['counts'])}")
    return 0


def run_detect_train(spec: DetectTrainCmd) -> int:
    from hybridnav.perception.train_detector import DetectTrainConfig, train_detector

    cfg = DetectTrainConfig(
        epochs=spec.epochs,
        batch_size=spec.batch_size,
        width=spec.width,
        seed=spec.seed,
        learning_rate=spec.lr,
        anchors=spec.anchors,
        ema=not spec.no_ema,
    )
    s = train_detector(spec.data, spec.out, cfg, resume=spec.resume)
    print(f"best mAP@0.5 {s['best_map50']:.3f}; wrote {spec.out}/detector.pt, detector.onnx and train.json")
    return 0


def run_detect_eval(spec: DetectEvalCmd) -> int:
    from hybridnav.perception.detectors import shipped_model_path
    from hybridnav.perception.train_detector import evaluate_onnx

    model = spec.model or str(shipped_model_path())
    r = evaluate_onnx(model, spec.data, spec.split)
    print(
        f"{model} on {spec.data} ({spec.split}, {r['frames']:.0f} frames): mAP@0.5 {r['map50']:.3f}, "
        f"median centre error {r['center_error_px_median']:.2f} px, targets found {r['found']:.3f}"
    )
    if spec.json:
        atomic_write_text(spec.json, json.dumps({"model": str(model), "data": str(spec.data), **r}))
    return 0


#: ``hybridnav detect WHAT``
COMMANDS: dict[str, Command[Any]] = {
    "dataset": Command(DatasetCmd, run_dataset),
    "train": Command(DetectTrainCmd, run_detect_train, needing(need("detect"))),
    "eval": Command(DetectEvalCmd, run_detect_eval, needing(need("detect", "onnxruntime", "pycocotools"))),
}
