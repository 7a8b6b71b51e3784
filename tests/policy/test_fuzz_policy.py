"""Policy files, fuzzed; a zipped file that is no policy. See :mod:`fuzzing` for the property."""

from __future__ import annotations

import io
import json
import pathlib
import zipfile

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fuzzing import CASES, _bytes_mutations, _expect_ours, values


def _policy_bytes() -> bytes:
    from hybridnav.policy import NumpyPolicy

    rng = np.random.default_rng(0)
    pol = NumpyPolicy([(rng.normal(size=(25, 8)), np.zeros(8)), (rng.normal(size=(8, 2)), np.zeros(2))], {"beams": 24})
    buf = io.BytesIO()
    np.savez(
        buf,
        **{f"W{i}": w for i, (w, _) in enumerate(pol.weights)},
        **{f"b{i}": b for i, (_, b) in enumerate(pol.weights)},
    )
    return buf.getvalue()


@given(data=st.data())
def test_policy_file_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    from hybridnav.policy import NumpyPolicy

    CASES["policy file"] += 1
    raw = _policy_bytes()
    path = tmp_path_factory.mktemp("pol") / "p.npz"
    kind = data.draw(st.sampled_from(["bytes", "arrays"]))
    if kind == "bytes":
        path.write_bytes(_bytes_mutations(data, raw))
    else:  # well-formed npz, wrong contents: shapes, dtypes, NaN weights, odd metadata
        with np.load(io.BytesIO(raw)) as z:
            arrays = {k: z[k] for k in z.files}
        key = data.draw(st.sampled_from(sorted(arrays)))
        arrays[key] = data.draw(
            st.sampled_from(
                [
                    np.full_like(arrays[key], np.nan),
                    np.full_like(arrays[key], np.inf),
                    arrays[key].T,
                    arrays[key][..., :1],
                    np.zeros(0),
                    np.array("text"),
                    arrays[key].astype(np.int8),
                ]
            )
        )
        if data.draw(st.booleans()):
            arrays["meta"] = np.frombuffer(json.dumps(data.draw(values)).encode(), dtype=np.uint8)
        np.savez(path, **arrays)
    pol = _expect_ours(NumpyPolicy.load, path)
    if pol is not None:
        obs = np.zeros(pol.weights[0][0].shape[0])
        act = pol.act(obs)
        assert act.shape == (2,) and np.all(np.isfinite(act)) and np.all(np.abs(act) <= 1.0)


def test_a_zipped_policy_that_is_no_policy_is_refused(tmp_path: pathlib.Path) -> None:
    from hybridnav.policy import NumpyPolicy, PolicyError

    with zipfile.ZipFile(tmp_path / "p.npz", "w") as z:
        z.writestr("W0.npy", b"not an array")
    with pytest.raises(PolicyError, match="not a (readable|hybridnav) policy file"):
        NumpyPolicy.load(tmp_path / "p.npz")
