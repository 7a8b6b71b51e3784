"""Slow, plain references for the perception kernels (test oracles; nothing in the package calls them)."""

from __future__ import annotations

import numpy as np

from hybridnav.perception.postprocess import nms


def postprocess_reference(
    decoded: np.ndarray,
    conf_threshold: float = 0.25,
    iou_threshold: float = 0.45,
    max_det: int = 100,
    max_nms: int = 3000,
) -> list[np.ndarray]:
    """:func:`hybridnav.perception.postprocess.postprocess` in NumPy array operations, for every row."""
    out = []
    for d in np.asarray(decoded, dtype=np.float32):
        cls_p = d[:, 5:] if d.shape[1] > 5 else np.ones_like(d[:, 4:5])
        joint = d[:, 4:5] * cls_p
        cls = joint.argmax(1)
        score = joint[np.arange(len(d)), cls]
        m = np.flatnonzero(score > conf_threshold)
        if len(m) > max_nms:
            m = m[np.argsort(-score[m], kind="stable")[:max_nms]]
        d, score, cls = d[m], score[m], cls[m]
        xyxy = np.concatenate([d[:, :2] - d[:, 2:4] / 2, d[:, :2] + d[:, 2:4] / 2], 1)
        # class-aware NMS: shift each class's boxes apart so that boxes of different classes never overlap
        keep = nms(xyxy + cls[:, None].astype(np.float32) * 4096.0, score, iou_threshold)[:max_det]
        out.append(np.concatenate([xyxy[keep], score[keep, None], cls[keep, None].astype(np.float32)], 1))
    return out
