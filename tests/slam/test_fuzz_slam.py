"""SLAM inputs: CARMEN logs, bags, graph folders, relations and poses files, fuzzed (the property: :mod:`fuzzing`)."""

from __future__ import annotations

import io
import json
import math
import pathlib
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from extras_skip import needs_extra, require_extra
from fuzzing import CASES, SLAM_DATA, _bytes_mutations, _expect_ours, _mutate

_SLAM_BAG: list[pathlib.Path] = []
_GRAPH: list[pathlib.Path] = []


def _carmen_head() -> bytes:
    import lzma

    text = lzma.decompress((SLAM_DATA / "intel_excerpt.log.xz").read_bytes()).decode()
    return "".join(text.splitlines(True)[:60]).encode()


@given(data=st.data())
def test_carmen_log_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    """``slam build --log`` on truncated, corrupted and random CARMEN logs (plain and xz)."""
    import lzma

    from hybridnav.slam.logs import read_carmen

    CASES["CARMEN log"] += 1
    raw = _bytes_mutations(data, _carmen_head())
    compress = data.draw(st.booleans())
    f = tmp_path_factory.mktemp("carmen") / ("d.log.xz" if compress else "d.log")
    f.write_bytes(lzma.compress(raw) if compress and data.draw(st.booleans()) else raw)
    d = _expect_ours(read_carmen, f)
    if d is not None:
        assert len(d) >= 2 and np.isfinite(d.odom).all() and d.ranges.shape == (len(d), d.angles.shape[0])


def _slam_bag() -> pathlib.Path:
    if not _SLAM_BAG:
        import tempfile

        from hybridnav.explore.drive import simulated_drive, write_drive_bag

        sd = simulated_drive("turtlebot3_world", seed=0)
        sd.drive, sd.truth = sd.drive.slice(0, 20), sd.truth[:20]
        _SLAM_BAG.append(write_drive_bag(sd, pathlib.Path(tempfile.mkdtemp()) / "drive"))
    return _SLAM_BAG[0]


@given(data=st.data())
@needs_extra("slam")
def test_slam_bag_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    """``slam build --bag`` on rosbag2 drives whose data file or metadata is truncated or corrupted."""
    import shutil

    from hybridnav.slam.logs import read_bag

    CASES["SLAM bag"] += 1
    bag = tmp_path_factory.mktemp("slambag") / "b"
    shutil.copytree(_slam_bag(), bag)
    target = data.draw(st.sampled_from(sorted(p.name for p in bag.iterdir())))
    (bag / target).write_bytes(_bytes_mutations(data, (bag / target).read_bytes()))
    d = _expect_ours(read_bag, bag)
    if d is not None:
        assert len(d) >= 2 and np.isfinite(d.odom).all()


def _graph_folder() -> pathlib.Path:
    if not _GRAPH:
        import tempfile

        from hybridnav.slam.logs import read_carmen
        from hybridnav.slam.mapper import build_map
        from hybridnav.slam.output import write_result

        d = read_carmen(SLAM_DATA / "intel_excerpt.log.xz").slice(0, 120)
        out = pathlib.Path(tempfile.mkdtemp()) / "m"
        write_result(build_map(d), out)
        _GRAPH.append(out)
    return _GRAPH[0]


@given(data=st.data())
def test_slam_graph_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    """``slam build --continue`` on graph files with mutated fields, bytes or points."""
    import shutil

    require_extra("slam", "gtsam")
    from hybridnav.slam.store import load_mapper

    CASES["SLAM graph"] += 1
    folder = tmp_path_factory.mktemp("graph") / "m"
    shutil.copytree(_graph_folder(), folder)
    if data.draw(st.booleans()):
        tree = json.loads((folder / "graph.json").read_text())
        (folder / "graph.json").write_text(json.dumps(_mutate(tree, data)))
    else:
        name = data.draw(st.sampled_from(["graph.json", "graph.npz"]))
        (folder / name).write_bytes(_bytes_mutations(data, (folder / name).read_bytes()))
    m = _expect_ours(load_mapper, folder)
    if m is not None:
        assert np.isfinite(m.poses).all() and len(m.keyframes) == m.poses.shape[0]


@given(data=st.data())
def test_relations_and_poses_fuzz(data: st.DataObject, tmp_path_factory: pytest.TempPathFactory) -> None:
    """``slam eval`` on mutated relations and poses files."""
    from hybridnav.slam.metrics import read_poses, read_relations, score_relations

    CASES["SLAM relations / poses"] += 1
    folder = tmp_path_factory.mktemp("rel")
    rel = b"".join((SLAM_DATA / "intel_excerpt.relations").read_bytes().splitlines(True)[:20])
    poses = b"".join(f"{t} 0 0 0\n".encode() for t in np.loadtxt(io.BytesIO(rel))[:, :2].ravel())
    (folder / "r").write_bytes(_bytes_mutations(data, rel) if data.draw(st.booleans()) else rel)
    (folder / "p").write_bytes(_bytes_mutations(data, poses) if data.draw(st.booleans()) else poses)

    def score() -> Any:
        t, p = read_poses(folder / "p")
        return score_relations(t, p, read_relations(folder / "r"))

    s = _expect_ours(score)
    if s is not None:
        assert s.relations >= 1 and math.isfinite(s.trans_mean_m)
