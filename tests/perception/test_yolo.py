"""YOLO-v7-tiny: the network's shapes and size, and its box decoding."""

from __future__ import annotations

from typing import Any

import pytest

from extras_skip import require_extra

require_extra("detect", "torch")
import torch

from hybridnav.perception.postprocess import ANCHORS
from hybridnav.perception.yolo import YoloV7Tiny, decode


def test_output_shapes_size_and_width() -> None:
    m = YoloV7Tiny(classes=2).eval()
    outs = m(torch.zeros(1, 3, 128, 160))
    assert [tuple(o.shape) for o in outs] == [(1, 3, 16, 20, 7), (1, 3, 8, 10, 7), (1, 3, 4, 5, 7)]
    n = sum(p.numel() for p in m.parameters())
    assert 5.5e6 < n < 6.5e6  # the published YOLOv7-tiny has about 6 M parameters
    small = YoloV7Tiny(classes=1, width=0.25)
    assert sum(p.numel() for p in small.parameters()) < n / 8
    with pytest.raises(ValueError, match="multiples of 32"):
        m(torch.zeros(1, 3, 120, 160))


def test_decode_places_boxes_by_cell_stride_and_anchor() -> None:
    # zero logits: sigmoid 0.5 -> centre at (cell + 0.5) * stride, size = anchor
    outs = [torch.zeros(1, 3, 32 // s, 64 // s, 6) for s in (8, 16, 32)]
    boxes = decode(outs, torch.tensor(ANCHORS, dtype=torch.float32))
    assert boxes.shape == (1, 3 * (4 * 8 + 2 * 4 + 1 * 2), 6)
    first = boxes[0, 0]
    assert first[:4].tolist() == pytest.approx([4.0, 4.0, 10.0, 13.0])
    assert first[4:].tolist() == pytest.approx([0.5, 0.5])
    # the last box of the stride-32 scale: cell (1, 0) of row 0, anchor 3
    assert boxes[0, -1, :4].tolist() == pytest.approx([48.0, 16.0, 373.0, 326.0])


def test_a_tiny_model_learns_a_few_steps_and_the_loss_falls() -> None:
    from hybridnav.perception.yolo import YoloLoss, box_ciou

    # CIoU: identical boxes 1, disjoint ones below 0
    b = torch.tensor([[10.0, 10.0, 4.0, 6.0]])
    assert float(box_ciou(b, b)) == pytest.approx(1.0, abs=1e-6)
    assert float(box_ciou(b, torch.tensor([[30.0, 30.0, 4.0, 6.0]]))) < 0.0

    g = torch.Generator().manual_seed(0)
    imgs = torch.rand(8, 3, 64, 96, generator=g) * 0.3
    targets = []
    for i in range(8):
        w, h = 8 + int(torch.randint(0, 16, (1,), generator=g)), 12 + int(torch.randint(0, 20, (1,), generator=g))
        x0, y0 = int(torch.randint(0, 96 - w, (1,), generator=g)), int(torch.randint(0, 64 - h, (1,), generator=g))
        imgs[i, 0, y0 : y0 + h, x0 : x0 + w] = 0.9  # a red box
        targets.append([i, 0, x0 + w / 2, y0 + h / 2, w, h])
    t = torch.tensor(targets, dtype=torch.float32)
    torch.manual_seed(0)
    model = YoloV7Tiny(classes=1, width=0.25)
    loss_fn = YoloLoss(model)
    opt = torch.optim.Adam(model.parameters(), lr=2e-3)
    losses = []
    for _ in range(40):
        loss, parts = loss_fn(model(imgs), t)
        assert all(v == v for v in parts.values())  # finite parts
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert sum(losses[-5:]) / 5 < 0.5 * sum(losses[:5]) / 5
    # no targets at all: only the objectness term, still finite
    loss0, parts0 = loss_fn(model(imgs[:2]), torch.zeros((0, 6)))
    assert torch.isfinite(loss0) and parts0["box"] == 0.0


def test_detection_dataset_is_seeded_and_in_the_yolo_format(tmp_path: object) -> None:
    import json
    import pathlib

    from hybridnav.cli import main

    out = pathlib.Path(str(tmp_path))
    assert main(["detect", "dataset", "--out", str(out / "a"), "--train", "24", "--val", "6", "--maps", "map2"]) == 0
    main(["detect", "dataset", "--out", str(out / "b"), "--train", "24", "--val", "6", "--maps", "map2"])
    meta = json.loads((out / "a" / "meta.json").read_text())
    assert meta["counts"]["train"]["frames"] == 24 and 0 < meta["counts"]["train"]["with_target"] < 24
    n_labelled = 0
    for split in ("train", "val"):
        for lab in sorted((out / "a" / "labels" / split).glob("*.txt")):
            text = lab.read_text()
            assert text == (out / "b" / "labels" / split / lab.name).read_text()  # same seed, same set
            assert (out / "a" / "images" / split / (lab.stem + ".png")).exists()
            if text:
                c, *box = text.split()
                assert c in ("0", "1") and all(0.0 < float(v) <= 1.0 for v in box)
                n_labelled += 1
    assert n_labelled == meta["counts"]["train"]["with_target"] + meta["counts"]["val"]["with_target"]
    assert "names: ['box', 'trophy']" in (out / "a" / "data.yaml").read_text()


def _reference_nms(boxes: object, scores: object, iou_threshold: float) -> list[int]:
    """Greedy NMS from the full IoU matrix, written the slow obvious way."""
    import numpy as np

    b, sc = np.asarray(boxes, dtype=np.float64), np.asarray(scores, dtype=np.float64)
    n = len(b)
    iou = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            iw = max(0.0, min(b[i, 2], b[j, 2]) - max(b[i, 0], b[j, 0]))
            ih = max(0.0, min(b[i, 3], b[j, 3]) - max(b[i, 1], b[j, 1]))
            area = (b[i, 2] - b[i, 0]) * (b[i, 3] - b[i, 1]) + (b[j, 2] - b[j, 0]) * (b[j, 3] - b[j, 1])
            iou[i, j] = iw * ih / (area - iw * ih)
    removed: set[int] = set()
    keep = []
    for i in sorted(range(n), key=lambda k: -sc[k]):
        if i not in removed:
            keep.append(i)
            removed |= {j for j in range(n) if iou[i, j] > iou_threshold}
    return keep


def test_nms_matches_a_brute_force_reference_and_postprocess_is_class_aware() -> None:
    import numpy as np

    from hybridnav.perception.postprocess import nms, postprocess

    boxes = np.array([[0, 0, 10, 10], [1, 1, 11, 11], [20, 20, 30, 30]], dtype=np.float32)
    assert nms(boxes, np.array([0.9, 0.8, 0.7]), 0.45).tolist() == [0, 2]
    assert nms(boxes, np.array([0.5, 0.8, 0.7]), 0.45).tolist() == [1, 2]
    rng = np.random.default_rng(0)
    for _ in range(20):
        xy = rng.uniform(0, 50, (40, 2))
        many = np.concatenate([xy, xy + rng.uniform(2, 20, (40, 2))], 1)
        sc = rng.random(40)
        assert nms(many, sc, 0.45).tolist() == _reference_nms(many, sc, 0.45)
    # decoded rows: cx, cy, w, h, objectness, p(class 0), p(class 1)
    d = np.array(
        [
            [
                [5, 5, 10, 10, 0.9, 0.9, 0.1],
                [6, 6, 10, 10, 0.8, 0.9, 0.1],
                [6, 6, 10, 10, 0.8, 0.1, 0.9],
                [55, 55, 10, 10, 0.1, 0.5, 0.5],
            ]
        ]
    )
    (out,) = postprocess(d, conf_threshold=0.25, iou_threshold=0.45)
    # one box per class survives at the same place (class-aware NMS); the low-confidence one is dropped
    assert out.shape == (2, 6) and sorted(out[:, 5].tolist()) == [0.0, 1.0]
    assert out[0, :4].tolist() == pytest.approx([0, 0, 10, 10])
    with pytest.raises(ValueError, match="B, N, 5"):
        postprocess(np.zeros((4, 7)))


def test_numpy_decoding_matches_the_torch_decoding() -> None:
    import numpy as np

    from hybridnav.perception.postprocess import decode_raw

    g = torch.Generator().manual_seed(0)
    outs = [torch.randn(2, 3, 64 // s, 96 // s, 7, generator=g) * 3 for s in (8, 16, 32)]
    ref = decode(outs, torch.tensor(ANCHORS, dtype=torch.float32)).numpy()
    np.testing.assert_allclose(decode_raw([o.numpy() for o in outs]), ref, rtol=1e-5, atol=1e-4)


def test_fitted_anchors_cover_the_box_sizes() -> None:
    import numpy as np

    from hybridnav.perception.yolo import fit_anchors

    rng = np.random.default_rng(0)
    # three size clusters: slivers, middling, large
    wh = np.concatenate([rng.normal(c, 0.1 * np.asarray(c), (200, 2)) for c in ((2, 10), (12, 20), (30, 42))]).clip(1)
    a = np.asarray(fit_anchors(wh, rng=np.random.default_rng(1)))
    assert a.shape == (3, 3, 2)
    areas = a.prod(2).ravel()
    assert (np.diff(areas) >= 0).all()  # small anchors at stride 8, large at 32

    # every box is within YOLO's 4x width / height ratio of some anchor; the published 640-px anchors miss slivers
    def matched(anchors: object) -> float:
        r = wh[:, None, :] / np.asarray(anchors).reshape(1, -1, 2)
        return float((np.maximum(r, 1 / r).max(2) < 4.0).any(1).mean())

    assert matched(a) == 1.0 and matched(ANCHORS) < 0.7
    with pytest.raises(ValueError, match="at least 9 boxes"):
        fit_anchors(wh[:3])


def test_detector_training_writes_a_checkpoint_and_reports_map(tmp_path: object) -> None:
    import json
    import pathlib

    import numpy as np

    from hybridnav.perception.dataset import make_dataset
    from hybridnav.perception.onnx_detector import OnnxDetector
    from hybridnav.perception.train_detector import (
        DetectTrainConfig,
        load_detector,
        load_split,
        to_tensor,
        train_detector,
    )

    root = pathlib.Path(str(tmp_path))
    make_dataset(root / "ds", n_train=32, n_val=8, seed=1, maps=["map1"], progress=False)
    imgs, labels = load_split(root / "ds", "val")
    assert imgs.shape == (8, 120, 160, 3) and len(labels) == 8
    s = train_detector(root / "ds", root / "det", DetectTrainConfig(epochs=2, batch_size=16), progress=False)
    assert [h["epoch"] for h in s["history"]] == [1, 2]
    assert all(0.0 <= h["map50"] <= 1.0 for h in s["history"])
    ck = torch.load(root / "det" / "detector.pt", weights_only=False)
    assert set(ck) >= {"state_dict", "config", "eval", "anchors"} and json.loads(
        (root / "det" / "train.json").read_text()
    )
    assert np.asarray(ck["anchors"]).shape == (3, 3, 2)  # fitted to the data set's boxes
    # the best epoch is exported too, and the ONNX model gives the checkpoint's boxes
    model = load_detector(root / "det" / "detector.pt")
    x = to_tensor(imgs[:1])
    with torch.no_grad():
        ref = decode(model(x), torch.as_tensor(model.anchors)).numpy()
    det = OnnxDetector(root / "det" / "detector.onnx")
    (ours,) = det.session.run(None, {"images": x.numpy()})
    np.testing.assert_allclose(ours, ref, rtol=1e-4, atol=1e-3)
    with pytest.raises(FileNotFoundError, match="detect train"):
        load_detector(root / "nothing.pt")
    with pytest.raises(FileNotFoundError, match="detect dataset"):
        load_split(root / "nothing", "train")


def test_onnx_export_matches_pytorch_and_the_detector_checks_its_input(tmp_path: object) -> None:
    import pathlib

    import numpy as np
    import onnxruntime as ort

    from hybridnav.perception.onnx_detector import OnnxDetector
    from hybridnav.perception.yolo import export_onnx

    root = pathlib.Path(str(tmp_path))
    torch.manual_seed(0)
    model = YoloV7Tiny(classes=2, width=0.25).eval()
    export_onnx(model, root / "m.onnx")
    x = torch.rand(1, 3, 128, 160)
    (ours,) = ort.InferenceSession(str(root / "m.onnx")).run(None, {"images": x.numpy()})
    with torch.no_grad():
        ref = decode(model(x), torch.as_tensor(model.anchors)).numpy()
    np.testing.assert_allclose(ours, ref, rtol=1e-4, atol=1e-3)
    det = OnnxDetector(root / "m.onnx", conf_threshold=0.0)
    found = det.detect(np.zeros((120, 160, 3), dtype=np.uint8))
    assert all(0 <= d.left <= d.right < 160 and 0 <= d.top <= d.bottom < 120 for d in found)
    for bad, msg in [
        (np.zeros((120, 160), dtype=np.uint8), "shape"),
        (np.zeros((120, 160, 3), dtype=np.float32), "uint8"),
        (np.zeros((0, 160, 3), dtype=np.uint8), "shape"),
    ]:
        with pytest.raises(ValueError, match=msg):
            det.detect(bad)
    assert det.labels == ("box", "trophy") and not det.centre_pad  # from the model's metadata
    (root / "bad.onnx").write_bytes(b"not a model")
    with pytest.raises(ValueError, match="not a loadable ONNX model"):
        OnnxDetector(root / "bad.onnx")
    with pytest.raises(FileNotFoundError):
        OnnxDetector(root / "none.onnx")


def test_the_official_yolov7_export_layouts_give_the_same_detections(tmp_path: object) -> None:
    import pathlib

    import numpy as np

    from hybridnav.perception.onnx_detector import OnnxDetector
    from hybridnav.perception.yolo import export_onnx

    root = pathlib.Path(str(tmp_path))
    torch.manual_seed(0)
    model = YoloV7Tiny(classes=2, width=0.25).eval()
    with torch.no_grad():  # an untrained net gives near-equal scores: spread them, and raise the objectness
        for conv in model.detect:
            conv.weight *= 30.0
            conv.bias.view(3, -1)[:, 4] += 4.0
    frame = (np.random.default_rng(0).random((120, 160, 3)) * 255).astype(np.uint8)
    found = {}
    for layout in ("yolov7-grid", "yolov7-raw", "yolov7-end2end"):
        export_onnx(model, root / f"{layout}.onnx", layout=layout, conf_threshold=0.5)
        det = OnnxDetector(root / f"{layout}.onnx", conf_threshold=0.5, labels=["a", "b"])
        assert det.layout == layout and det.centre_pad and (det.in_h, det.in_w) == (128, 160)
        d = det.raw_detections(frame)
        found[layout] = d[np.lexsort(d.T[::-1])]  # NMS ties may come out in any order
        assert len(d) > 3 and {x.label for x in det.detect(frame)} <= {"a", "b"}
    np.testing.assert_allclose(found["yolov7-raw"], found["yolov7-grid"], atol=1e-3)
    np.testing.assert_allclose(found["yolov7-end2end"], found["yolov7-grid"], atol=1e-3)
    # the raw layout needs anchors of the right shape
    with pytest.raises(ValueError, match="anchors must be"):
        OnnxDetector(root / "yolov7-raw.onnx", anchors=[[1, 2]])


def test_the_shipped_detector_finds_the_target_in_rendered_frames() -> None:
    import importlib.resources
    import math

    from hybridnav.envs.nav import NavEnv
    from hybridnav.perception.onnx_detector import OnnxDetector

    path = importlib.resources.files("hybridnav.perception") / "models" / "target_yolov7tiny.onnx"
    det = OnnxDetector(str(path))
    env = NavEnv(map="map2", frames=True)
    hits, errors, frames = 0, [], 0
    for seed in range(12):
        _, info = env.reset(seed=seed)
        x, y, _ = info["pose"]
        gx, gy = info["goal"]
        _, info = env.reset(options={"start": (x, y, math.atan2(gy - y, gx - x)), "goal": (gx, gy)})
        tb = info["target_bbox"]
        if tb[0] < 0:
            continue  # hidden behind a cylinder
        frames += 1
        found = det.detect(info["frame"])
        if found:
            hits += 1
            errors.append(abs(found[0].center_column - (tb[0] + tb[2]) / 2))
    assert frames >= 8 and hits >= frames - 1
    assert sorted(errors)[len(errors) // 2] < 3.0  # median centre error (px) at 160 px width


def test_detector_training_resumes_where_it_stopped_and_evaluates_onnx(
    tmp_path: object, monkeypatch: pytest.MonkeyPatch
) -> None:
    import json
    import pathlib

    from hybridnav.cli import main
    from hybridnav.perception.dataset import make_dataset
    from hybridnav.perception.train_detector import DetectTrainConfig, train_detector

    root = pathlib.Path(str(tmp_path))
    make_dataset(root / "ds", n_train=32, n_val=8, seed=2, maps=["map1"], progress=False)
    one = DetectTrainConfig(epochs=2, batch_size=16)
    full = train_detector(root / "ds", root / "a", one, progress=False)
    # a run interrupted during its second epoch's evaluation continues from last.pt to the same result
    import hybridnav.perception.train_detector as td

    real = td.evaluate_detector
    calls = []

    def interrupted(*a: object, **k: object) -> dict[str, float]:
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*a, **k)  # type: ignore[arg-type]

    monkeypatch.setattr(td, "evaluate_detector", interrupted)
    with pytest.raises(KeyboardInterrupt):
        train_detector(root / "ds", root / "b", one, progress=False)
    monkeypatch.setattr(td, "evaluate_detector", real)
    assert torch.load(root / "b" / "last.pt", weights_only=False)["epoch"] == 1
    resumed = train_detector(root / "ds", root / "b", one, progress=False, resume=True)
    assert [h["epoch"] for h in resumed["history"]] == [1, 2]
    assert resumed["history"][1]["loss"] == pytest.approx(full["history"][1]["loss"], rel=1e-4)
    with pytest.raises(ValueError, match="different configuration .*epochs"):
        train_detector(root / "ds", root / "b", DetectTrainConfig(epochs=3, batch_size=16), resume=True)
    with pytest.raises(FileNotFoundError, match="nothing to resume"):
        train_detector(root / "ds", root / "c", one, resume=True)
    assert full["best_map50"] == max(h["map50"] for h in full["history"])  # the best epoch is the one kept
    assert main(["detect", "eval", "--model", str(root / "a" / "detector.onnx"), "--data", str(root / "ds")]) == 0
    assert main(["detect", "eval", "--data", str(root / "ds"), "--json", str(root / "e.json")]) == 0
    assert json.loads((root / "e.json").read_text())["frames"] == 8.0


def test_bench_detect_times_both_detectors(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from hybridnav.cli import main

    assert main(["bench", "detect", "--quick", "--json"]) == 0
    recs = json.loads(capsys.readouterr().out)
    assert [r["detector"] for r in recs] == ["threshold", "onnx shipped"]
    assert all(r["median_ms"] > 0 and r["p95_ms"] >= r["median_ms"] and r["frames"] == 40 for r in recs)


def _reference_postprocess(d: Any, conf: float, iou: float) -> list[tuple[float, ...]]:
    """Every row scored (objectness x best class probability), kept above ``conf``, then the brute-force NMS per
    class; rows of x0, y0, x1, y1, score, class."""
    rows = []
    for r in d.tolist():
        probs = r[5:] or [1.0]
        k = max(range(len(probs)), key=lambda i: (r[4] * probs[i], -i))
        if r[4] * probs[k] > conf:
            rows.append((r[0] - r[2] / 2, r[1] - r[3] / 2, r[0] + r[2] / 2, r[1] + r[3] / 2, r[4] * probs[k], k))
    out = []
    for k in sorted({r[5] for r in rows}):
        mine = [r for r in rows if r[5] == k]
        out += [mine[i] for i in _reference_nms([r[:4] for r in mine], [r[4] for r in mine], iou)]
    return sorted(out, key=lambda r: -r[4])


def test_postprocess_matches_a_reference_that_scores_every_row() -> None:
    """The objectness pre-filter (rows that cannot reach the threshold dropped first) changes nothing: the same
    boxes as scoring every row, with class probabilities below 1 (the filter's case) and above (no filter)."""
    import numpy as np

    from hybridnav.perception.postprocess import postprocess

    rng = np.random.default_rng(3)
    for trial in range(40):
        n, classes = int(rng.integers(1, 60)), int(rng.integers(0, 3))
        d = rng.random((1, n, 5 + classes)).astype(np.float32)
        d[..., :2] *= 100
        d[..., 2:4] = d[..., 2:4] * 30 + 2
        if trial % 4 == 0:
            d[..., 5:] *= 1.6
        (out,) = postprocess(d, conf_threshold=0.2, iou_threshold=0.45)
        want = _reference_postprocess(d[0].astype(np.float64), 0.2, 0.45)
        assert out.shape == (len(want), 6), trial
        assert out[:, :5] == pytest.approx(np.array([w[:5] for w in want]).reshape(-1, 5), abs=1e-4), trial
        assert out[:, 5].tolist() == [float(w[5]) for w in want], trial


@pytest.mark.parametrize("classes", [0, 1, 3])
def test_the_compiled_postprocess_is_the_numpy_reference_bit_for_bit(classes: int) -> None:
    """Random heads with clustered boxes, tied scores and more candidates than the NMS takes (``max_nms``): the
    same boxes, in the same order, with the same float32 values."""
    import numpy as np

    from hybridnav.perception.postprocess import postprocess
    from hybridnav.perception.reference import postprocess_reference

    rng = np.random.default_rng(classes)
    for trial in range(30):
        n = int(rng.integers(1, 400))
        centres = rng.uniform(0, 320, (6, 2))
        d = np.empty((2, n, 5 + classes), dtype=np.float32)
        d[..., :2] = centres[rng.integers(0, 6, (2, n))] + rng.normal(0, 4, (2, n, 2))
        d[..., 2:4] = rng.uniform(4, 60, (2, n, 2))
        d[..., 4:] = rng.random((2, n, 1 + classes))
        if trial % 3 == 0:
            d[..., 4] = np.round(d[..., 4], 1)  # many equal scores: ties keep the rows' order
        kw = {"conf_threshold": float(rng.uniform(0.05, 0.5)), "iou_threshold": float(rng.uniform(0.2, 0.7)),
              "max_det": int(rng.integers(1, 50)), "max_nms": int(rng.integers(1, 200))}  # fmt: skip
        for got, want in zip(postprocess(d, **kw), postprocess_reference(d, **kw), strict=True):
            assert got.dtype == np.float32 and got.shape == want.shape
            np.testing.assert_array_equal(got, want)
