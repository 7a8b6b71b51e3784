"""Perception: detectors that find the target in a camera frame."""

from hybridnav.perception.threshold import Detection, ThresholdDetector

__all__ = ["Detection", "ThresholdDetector"]
