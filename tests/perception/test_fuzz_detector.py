"""Detector models (ONNX files), fuzzed. See :mod:`fuzzing` for the property."""

from __future__ import annotations

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from extras_skip import needs_extra
from fuzzing import CASES, _bytes_mutations, _expect_ours


@given(data=st.data())
@needs_extra("detect")
def test_detector_model_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    from hybridnav.perception.detectors import make_detector, shipped_model_path

    CASES["detector model"] += 1
    raw = shipped_model_path().read_bytes()
    path = tmp_path_factory.mktemp("onnx") / "m.onnx"
    path.write_bytes(_bytes_mutations(data, raw[:4096]) if data.draw(st.booleans()) else data.draw(st.binary()))
    assume(path.read_bytes() != raw)
    _expect_ours(make_detector, f"onnx:{path}")
