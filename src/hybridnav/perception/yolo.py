"""YOLO-v7-tiny in PyTorch (the paper's real-world detector, section 3.3, Figs. 8-10).

Layout as the paper and the YOLOv7 report describe it: CBL blocks (conv + batch norm + LeakyReLU 0.1), tiny ELAN
blocks (two 1x1 branches, two chained 3x3 convs on the second, the four concatenated and fused by a 1x1 conv),
max-pool downsampling, the tiny SPP block (SPPCSPC with 5/9/13 max pools), and an FPN + PAN neck feeding three
detection scales (strides 8, 16, 32) with three anchors each. ``width`` scales every channel count (1.0 = the
published 6 M-parameter model); the input size must be a multiple of 32.

Raw outputs per scale: (B, anchors, H, W, 5 + classes) logits. :func:`decode` turns them into boxes in input
pixels with YOLOv7's parameterization: ``xy = (2 sigmoid(t) - 0.5 + cell) * stride``,
``wh = (2 sigmoid(t))^2 * anchor``, objectness and class scores by sigmoid.

Also here: anchors fitted to a data set (:func:`fit_anchors`), the CIoU / objectness / class loss with its target
assignment (:class:`YoloLoss`) and ONNX export (:func:`export_onnx`); NMS and post-processing are NumPy, in
:mod:`hybridnav.perception.postprocess`.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from hybridnav.perception.postprocess import ANCHORS, STRIDES


class CBL(nn.Module):  # type: ignore[misc]
    """Conv (no bias) + BatchNorm + LeakyReLU(0.1)."""

    def __init__(self, c_in: int, c_out: int, k: int = 1, s: int = 1) -> None:
        super().__init__()
        self.conv = nn.Conv2d(c_in, c_out, k, s, k // 2, bias=False)
        self.bn = nn.BatchNorm2d(c_out, eps=1e-3, momentum=0.03)
        self.act = nn.LeakyReLU(0.1, inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y: torch.Tensor = self.act(self.bn(self.conv(x)))
        return y


class ELANTiny(nn.Module):  # type: ignore[misc]
    """Tiny ELAN: 1x1 -> a, 1x1 -> b, 3x3(b) -> c, 3x3(c) -> d, 1x1 fuse of [d, c, b, a]."""

    def __init__(self, c_in: int, c_mid: int, c_out: int) -> None:
        super().__init__()
        self.a = CBL(c_in, c_mid, 1)
        self.b = CBL(c_in, c_mid, 1)
        self.c = CBL(c_mid, c_mid, 3)
        self.d = CBL(c_mid, c_mid, 3)
        self.fuse = CBL(4 * c_mid, c_out, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        a = self.a(x)
        b = self.b(x)
        c = self.c(b)
        d = self.d(c)
        y: torch.Tensor = self.fuse(torch.cat([d, c, b, a], 1))
        return y


class SPPTiny(nn.Module):  # type: ignore[misc]
    """YOLOv7-tiny's SPPCSPC: one 1x1 branch; the other 1x1, max pools 5/9/13, concatenated and fused; then both."""

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__()
        self.a = CBL(c_in, c_out, 1)
        self.b = CBL(c_in, c_out, 1)
        self.pools = nn.ModuleList(nn.MaxPool2d(k, 1, k // 2) for k in (5, 9, 13))
        self.spp = CBL(4 * c_out, c_out, 1)
        self.fuse = CBL(2 * c_out, c_out, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b = self.b(x)
        s = self.spp(torch.cat([b] + [p(b) for p in self.pools], 1))
        y: torch.Tensor = self.fuse(torch.cat([s, self.a(x)], 1))
        return y


class YoloV7Tiny(nn.Module):  # type: ignore[misc]
    """YOLO-v7-tiny for ``classes`` classes; ``width`` scales the channels (1.0 = published)."""

    def __init__(self, classes: int = 1, width: float = 1.0, anchors: Any = ANCHORS) -> None:
        super().__init__()
        if classes < 1 or not width > 0:
            raise ValueError(f"YoloV7Tiny needs classes >= 1 and width > 0, got {classes}, {width}")

        def c(n: int) -> int:
            return max(8, int(round(n * width / 8)) * 8)

        self.classes = classes
        self.width = width
        self.register_buffer("anchors", torch.tensor(anchors, dtype=torch.float32))  # (3, 3, 2)
        self.no = 5 + classes
        # backbone
        self.stem = nn.Sequential(CBL(3, c(32), 3, 2), CBL(c(32), c(64), 3, 2))
        self.e1 = ELANTiny(c(64), c(32), c(64))
        self.pool = nn.MaxPool2d(2, 2)
        self.e2 = ELANTiny(c(64), c(64), c(128))  # C3, stride 8
        self.e3 = ELANTiny(c(128), c(128), c(256))  # C4, stride 16
        self.e4 = ELANTiny(c(256), c(256), c(512))  # C5, stride 32
        # neck: FPN (top-down) then PAN (bottom-up)
        self.spp = SPPTiny(c(512), c(256))
        self.lat5 = CBL(c(256), c(128), 1)
        self.lat4 = CBL(c(256), c(128), 1)
        self.up = nn.Upsample(scale_factor=2, mode="nearest")
        self.td4 = ELANTiny(c(256), c(64), c(128))
        self.lat4b = CBL(c(128), c(64), 1)
        self.lat3 = CBL(c(128), c(64), 1)
        self.td3 = ELANTiny(c(128), c(32), c(64))  # P3 out
        self.down3 = CBL(c(64), c(128), 3, 2)
        self.bu4 = ELANTiny(c(256), c(64), c(128))  # P4 out
        self.down4 = CBL(c(128), c(256), 3, 2)
        self.bu5 = ELANTiny(c(512), c(128), c(256))  # P5 out
        # heads
        self.out3 = CBL(c(64), c(128), 3)
        self.out4 = CBL(c(128), c(256), 3)
        self.out5 = CBL(c(256), c(512), 3)
        self.detect = nn.ModuleList(nn.Conv2d(ch, 3 * self.no, 1) for ch in (c(128), c(256), c(512)))

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """Raw logits per scale, each (B, 3, H / stride, W / stride, 5 + classes)."""
        if x.ndim != 4 or x.shape[1] != 3 or x.shape[2] % 32 or x.shape[3] % 32:
            raise ValueError(f"input must be (B, 3, H, W) with H and W multiples of 32, got {tuple(x.shape)}")
        x = self.e1(self.stem(x))
        c3 = self.e2(self.pool(x))
        c4 = self.e3(self.pool(c3))
        c5 = self.e4(self.pool(c4))
        p5 = self.spp(c5)
        t4 = self.td4(torch.cat([self.up(self.lat5(p5)), self.lat4(c4)], 1))
        p3 = self.td3(torch.cat([self.up(self.lat4b(t4)), self.lat3(c3)], 1))
        p4 = self.bu4(torch.cat([self.down3(p3), t4], 1))
        p5o = self.bu5(torch.cat([self.down4(p4), p5], 1))
        outs = []
        for head, conv, feat in zip((self.out3, self.out4, self.out5), self.detect, (p3, p4, p5o), strict=True):
            y = conv(head(feat))
            b, _, h, w = y.shape
            outs.append(y.view(b, 3, self.no, h, w).permute(0, 1, 3, 4, 2).contiguous())
        return outs


def fit_anchors(
    wh: Any, strides: tuple[int, ...] = STRIDES, per_scale: int = 3, rng: Any = None, iters: int = 100
) -> tuple[tuple[tuple[float, float], ...], ...]:
    """Anchors fitted to a data set's box sizes ``wh`` (M, 2) in input pixels: k-means with the 1 - IoU distance
    of boxes sharing a centre (YOLOv2's choice; YOLOv5/v7's autoanchor does the same before its genetic refinement),
    seeded by ``rng`` (a ``numpy.random.Generator``), sorted by area and handed out ``per_scale`` to each stride.
    The published anchors are sized for 640-pixel COCO images; at 160 x 128 most of them match no target."""
    import numpy as np

    x = np.asarray(wh, dtype=np.float64).reshape(-1, 2)
    x = x[(x > 0).all(1)]
    k = len(strides) * per_scale
    if len(x) < k:
        raise ValueError(f"fit_anchors needs at least {k} boxes, got {len(x)}")
    rng = rng if rng is not None else np.random.default_rng(0)

    def iou(a: Any, c: Any) -> Any:
        inter = np.minimum(a[:, None, 0], c[None, :, 0]) * np.minimum(a[:, None, 1], c[None, :, 1])
        return inter / (a[:, None].prod(2) + c[None].prod(2) - inter)

    # k-means++ style start: spread the seeds over the sizes
    centres = [x[int(rng.integers(len(x)))]]
    for _ in range(k - 1):
        d = 1.0 - iou(x, np.array(centres)).max(1)
        centres.append(x[int(rng.choice(len(x), p=d / d.sum()))] if d.sum() > 0 else x[int(rng.integers(len(x)))])
    c = np.array(centres)
    for _ in range(iters):
        assign = iou(x, c).argmax(1)
        new = np.array([np.median(x[assign == j], 0) if (assign == j).any() else c[j] for j in range(k)])
        if np.allclose(new, c):
            break
        c = new
    c = c[np.argsort(c.prod(1))]
    return tuple(
        tuple((round(float(a), 2), round(float(b), 2)) for a, b in c[i * per_scale : (i + 1) * per_scale])
        for i in range(len(strides))
    )


def decode(outputs: list[torch.Tensor], anchors: torch.Tensor) -> torch.Tensor:
    """(B, N, 5 + classes): boxes (cx, cy, w, h in input pixels), objectness and class probabilities."""
    rows = []
    for k, y in enumerate(outputs):
        b, na, h, w, no = y.shape
        s = torch.sigmoid(y)
        gy, gx = torch.meshgrid(torch.arange(h, dtype=y.dtype), torch.arange(w, dtype=y.dtype), indexing="ij")
        grid = torch.stack([gx, gy], -1).view(1, 1, h, w, 2)
        xy = (s[..., :2] * 2.0 - 0.5 + grid) * STRIDES[k]
        wh = (s[..., 2:4] * 2.0) ** 2 * anchors[k].view(1, na, 1, 1, 2)
        rows.append(torch.cat([xy, wh, s[..., 4:]], -1).view(b, -1, no))
    return torch.cat(rows, 1)


def box_ciou(a: torch.Tensor, b: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """Complete IoU of boxes (..., 4) as (cx, cy, w, h), element-wise (Zheng et al. 2020)."""
    ax0, ay0, ax1, ay1 = (
        a[..., 0] - a[..., 2] / 2,
        a[..., 1] - a[..., 3] / 2,
        a[..., 0] + a[..., 2] / 2,
        a[..., 1] + a[..., 3] / 2,
    )
    bx0, by0, bx1, by1 = (
        b[..., 0] - b[..., 2] / 2,
        b[..., 1] - b[..., 3] / 2,
        b[..., 0] + b[..., 2] / 2,
        b[..., 1] + b[..., 3] / 2,
    )
    inter = (torch.min(ax1, bx1) - torch.max(ax0, bx0)).clamp(0) * (torch.min(ay1, by1) - torch.max(ay0, by0)).clamp(0)
    union = a[..., 2] * a[..., 3] + b[..., 2] * b[..., 3] - inter + eps
    iou = inter / union
    cw = torch.max(ax1, bx1) - torch.min(ax0, bx0)
    ch = torch.max(ay1, by1) - torch.min(ay0, by0)
    c2 = cw**2 + ch**2 + eps
    rho2 = (a[..., 0] - b[..., 0]) ** 2 + (a[..., 1] - b[..., 1]) ** 2
    v = (4 / torch.pi**2) * (torch.atan(b[..., 2] / (b[..., 3] + eps)) - torch.atan(a[..., 2] / (a[..., 3] + eps))) ** 2
    with torch.no_grad():
        alpha = v / (v - iou + (1 + eps))
    ciou: torch.Tensor = iou - (rho2 / c2 + v * alpha)
    return ciou


class YoloLoss:
    """Box (1 - CIoU), objectness (BCE against the IoU) and class (BCE) losses with YOLOv5/v7's target assignment:
    a target goes to every anchor whose width and height ratios to it are within ``anchor_ratio``, in its own grid
    cell and the two nearest neighbouring cells (YOLOv7 trains its published weights with the OTA assignment on
    top of this; the plain assignment is the one its ``ComputeLoss`` uses)."""

    def __init__(
        self,
        model: YoloV7Tiny,
        box_gain: float = 0.05,
        obj_gain: float = 1.0,
        cls_gain: float = 0.5,
        anchor_ratio: float = 4.0,
        balance: tuple[float, float, float] = (4.0, 1.0, 0.4),
    ) -> None:
        self.model = model
        self.gains = (box_gain, obj_gain, cls_gain)
        self.anchor_ratio = anchor_ratio
        self.balance = balance
        self.bce = nn.BCEWithLogitsLoss()

    def __call__(self, outputs: list[torch.Tensor], targets: torch.Tensor) -> tuple[torch.Tensor, dict[str, float]]:
        """``targets`` (M, 6): image index, class, cx, cy, w, h in input pixels. Returns (loss, parts)."""
        device = outputs[0].device
        lbox = torch.zeros((), device=device)
        lobj = torch.zeros((), device=device)
        lcls = torch.zeros((), device=device)
        anchors = torch.as_tensor(self.model.anchors)
        offsets = torch.tensor([[0, 0], [1, 0], [0, 1], [-1, 0], [0, -1]], device=device, dtype=torch.float32)
        for k, y in enumerate(outputs):
            h, w = y.shape[2], y.shape[3]
            s = STRIDES[k]
            tobj = torch.zeros(y.shape[:4], device=device)
            if len(targets):
                anc = anchors[k] / s  # (3, 2) in cells
                t = targets.clone()
                t[:, 2:6] /= s
                r = t[None, :, 4:6] / anc[:, None, :]  # (na, M, 2)
                match = torch.max(r, 1 / r).max(2).values < self.anchor_ratio  # (na, M)
                ai, ti = match.nonzero(as_tuple=True)
                tt = t[ti]
                gxy = tt[:, 2:4]
                inv = torch.tensor([w, h], device=device, dtype=gxy.dtype) - gxy
                left, up = ((gxy % 1.0 < 0.5) & (gxy > 1.0)).T
                right, down = ((inv % 1.0 < 0.5) & (inv > 1.0)).T
                sel = torch.stack([torch.ones_like(left), left, up, right, down])  # (5, n): own cell + neighbours
                which, n_idx = sel.nonzero(as_tuple=True)
                ai, tt = ai[n_idx], tt[n_idx]
            if len(targets) and len(tt):
                gij = torch.floor(tt[:, 2:4] - offsets[which] * 0.5)
                gi = gij[:, 0].long().clamp(0, w - 1)
                gj = gij[:, 1].long().clamp(0, h - 1)
                bi = tt[:, 0].long()
                p = y[bi, ai, gj, gi]
                pxy = torch.sigmoid(p[:, :2]) * 2.0 - 0.5
                pwh = (torch.sigmoid(p[:, 2:4]) * 2.0) ** 2 * anc[ai]
                tbox = torch.cat([tt[:, 2:4] - torch.stack([gi, gj], 1).float(), tt[:, 4:6]], 1)
                ciou = box_ciou(torch.cat([pxy, pwh], 1), tbox)
                lbox = lbox + (1.0 - ciou).mean()
                tobj[bi, ai, gj, gi] = ciou.detach().clamp(0).to(tobj.dtype)
                if self.model.classes > 1:
                    tc = torch.zeros_like(p[:, 5:])
                    tc[torch.arange(len(tt)), tt[:, 1].long()] = 1.0
                    lcls = lcls + self.bce(p[:, 5:], tc)
            lobj = lobj + self.bce(y[..., 4], tobj) * self.balance[k]
        gb, go, gc = self.gains
        loss = (gb * lbox + go * lobj + gc * lcls) * outputs[0].shape[0]
        return loss, {"box": float(lbox.detach()), "obj": float(lobj.detach()), "cls": float(lcls.detach())}


#: ONNX layouts :func:`export_onnx` writes; the ``yolov7-*`` ones are those of the official YOLOv7 ``export.py``
LAYOUTS = ("hybridnav", "yolov7-raw", "yolov7-grid", "yolov7-end2end")


class _Exported(nn.Module):  # type: ignore[misc]
    """The network as one of :data:`LAYOUTS` exports it (see :func:`export_onnx`)."""

    def __init__(self, model: YoloV7Tiny, layout: str, max_det: int, iou: float, conf: float) -> None:
        super().__init__()
        self.model = model
        self.layout = layout
        self.max_det, self.iou, self.conf = max_det, iou, conf

    def forward(self, x: torch.Tensor) -> Any:
        raw = self.model(x)
        if self.layout == "yolov7-raw":
            return tuple(raw)
        boxes = decode(raw, torch.as_tensor(self.model.anchors))
        if self.layout == "hybridnav":
            return boxes
        if self.layout == "yolov7-grid":
            return (boxes, *raw)
        # yolov7-end2end: onnxruntime's NonMaxSuppression; rows of batch, x0, y0, x1, y1, class, score
        scores = boxes[..., 5:] * boxes[..., 4:5] if boxes.shape[-1] > 5 else boxes[..., 4:5]
        xyxy = torch.cat([boxes[..., :2] - boxes[..., 2:4] / 2, boxes[..., :2] + boxes[..., 2:4] / 2], -1)
        best, cls = scores.max(2, keepdim=True)
        shifted = xyxy + cls.float() * 4096.0  # class-aware: classes never overlap
        sel = _OrtNms.apply(shifted, best.transpose(1, 2).contiguous(), self.max_det, self.iou, self.conf)  # type: ignore[no-untyped-call]
        b, i = sel[:, 0], sel[:, 2]
        return torch.cat([b[:, None].float(), xyxy[b, i], cls[b, i].float(), best[b, i]], 1)


class _OrtNms(torch.autograd.Function):  # type: ignore[misc]
    """ONNX ``NonMaxSuppression`` (selected (K, 3): batch, class, box); tracing sees placeholder indices."""

    @staticmethod
    def forward(ctx: Any, boxes: torch.Tensor, scores: torch.Tensor, max_det: int, iou: float, conf: float) -> Any:
        k = min(max_det, boxes.shape[1])
        return torch.stack([torch.zeros(k), torch.zeros(k), torch.arange(k)], 1).long()

    @staticmethod
    def symbolic(g: Any, boxes: Any, scores: Any, max_det: int, iou: float, conf: float) -> Any:
        return g.op(
            "NonMaxSuppression",
            boxes,
            scores,
            g.op("Constant", value_t=torch.tensor([max_det], dtype=torch.int64)),
            g.op("Constant", value_t=torch.tensor([iou], dtype=torch.float32)),
            g.op("Constant", value_t=torch.tensor([conf], dtype=torch.float32)),
        )


def export_onnx(
    model: YoloV7Tiny,
    path: str | Any,
    height: int = 128,
    width: int = 160,
    layout: str = "hybridnav",
    names: tuple[str, ...] = ("box", "trophy"),
    max_det: int = 100,
    iou_threshold: float = 0.45,
    conf_threshold: float = 0.25,
) -> None:
    """Write the model as ONNX, atomically. Input ``images`` (1, 3, H, W) float RGB in [0, 1]. Layouts:

    - ``hybridnav``: output ``boxes`` (1, N, 5 + classes): cx, cy, w, h in input pixels, objectness, class
      probabilities; metadata ``names`` and ``letterbox`` = ``top-left`` (frames are padded right / bottom, as in
      training).
    - ``yolov7-grid`` (official ``export.py --grid``): output ``output`` as above, then the three raw head outputs.
    - ``yolov7-raw`` (official ``export.py`` without ``--grid``): the three raw heads (1, 3, H/s, W/s, 5 + classes),
      logits, to be decoded with the anchors.
    - ``yolov7-end2end`` (official ``--grid --end2end --max-wh``): NMS inside the graph, output ``output`` (K, 7):
      batch, x0, y0, x1, y1, class, score; ``max_det``, ``iou_threshold`` and ``conf_threshold`` are baked in.
    """
    import os
    import warnings

    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    model = model.eval()
    outputs = {
        "hybridnav": ["boxes"],
        "yolov7-grid": ["output", "raw8", "raw16", "raw32"],
        "yolov7-raw": ["raw8", "raw16", "raw32"],
        "yolov7-end2end": ["output"],
    }[layout]
    tmp = str(path) + ".tmp"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # tracer warnings about the shape checks, which hold for this fixed input
        torch.onnx.export(
            # a new module is in training mode, and export restores the mode it found
            _Exported(model, layout, max_det, iou_threshold, conf_threshold).eval(),
            (torch.zeros(1, 3, height, width),),
            tmp,
            input_names=["images"],
            output_names=outputs,
            dynamo=False,
            opset_version=17,
        )
    if layout == "hybridnav":
        import onnx

        m = onnx.load(tmp)
        onnx.helper.set_model_props(m, {"names": ",".join(names), "letterbox": "top-left", "producer": "hybridnav"})
        onnx.save(m, tmp)
    os.replace(tmp, path)
