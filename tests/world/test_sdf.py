"""Gazebo worlds (SDF) as maps, on hand-written worlds whose shapes are known."""

from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest

from hybridnav.world.maps import MapError
from hybridnav.world.registry import load_map
from hybridnav.world.sdf import load_sdf_world, pose_from_values, sdf_world


def _world(models: str, state: str = "") -> str:
    return f"<?xml version='1.0'?><sdf version='1.6'><world name='default'>{models}{state}</world></sdf>"


def _model(name: str, pose: str, geometry: str, link_pose: str = "0 0 0 0 0 0", col_pose: str = "0 0 0 0 0 0",
           inner: str = "") -> str:  # fmt: skip
    return (
        f"<model name='{name}'><static>1</static><pose frame=''>{pose}</pose>"
        f"<link name='link'><pose>{link_pose}</pose><collision name='c'><pose>{col_pose}</pose>"
        f"<geometry>{geometry}</geometry></collision><visual name='v'><geometry>{geometry}</geometry></visual>"
        f"</link>{inner}</model>"
    )


CYL = "<cylinder><radius>0.075</radius><length>1</length></cylinder>"
GROUND = (
    "<model name='ground_plane'><static>1</static><link name='link'><collision name='collision'><geometry>"
    "<plane><normal>0 0 1</normal><size>100 100</size></plane></geometry></collision></link></model>"
)


def test_poses_compose_from_model_link_and_collision_and_nested_models_add_theirs() -> None:
    inner = _model("leg", "1 0 0 0 0 0", CYL)  # 1 m along the parent's x, which is turned a quarter
    text = _world(GROUND + _model("table", "2 3 0 0 0 1.5707963267948966", CYL, "0.5 0 0 0 0 0", "0 0.25 0.5 0 0 0",
                                  inner))  # fmt: skip
    w = sdf_world(text, "t", "test.world")
    centres = sorted((round(c.center[0], 9), round(c.center[1], 9)) for c in w.circles)
    # the table's cylinder: model (2, 3) turned 90 deg, then link x 0.5 -> +y 0.5, collision y 0.25 -> -x 0.25
    # the leg: the parent's frame, 1 m along its x -> +y 1
    assert centres == [(1.75, 3.5), (2.0, 4.0)]
    assert all(c.radius == 0.075 for c in w.circles) and not w.boxes and not w.polygons


def test_a_yawed_box_is_a_box_and_a_tilted_one_is_its_outline_from_above() -> None:
    box = "<box><size>2 1 0.5</size></box>"
    w = sdf_world(_world(_model("b", "1 2 0.25 0 0 0.3", box)), "t", "t.world")
    assert len(w.boxes) == 1
    b = w.boxes[0]
    assert b.center == pytest.approx((1.0, 2.0)) and b.size == pytest.approx((2.0, 1.0)) and b.yaw == pytest.approx(0.3)
    # rolled 90 degrees about x: the 0.5 m height now lies along y, the 1 m width stands up
    tilted = sdf_world(_world(_model("b", "0 0 0.5 1.5707963267948966 0 0", box)), "t", "t.world")
    assert not tilted.boxes and len(tilted.polygons) == 1
    v = np.array(tilted.polygons[0].vertices)
    assert v[:, 0].min() == pytest.approx(-1.0) and v[:, 0].max() == pytest.approx(1.0)
    assert v[:, 1].min() == pytest.approx(-0.25) and v[:, 1].max() == pytest.approx(0.25)
    assert len(v) == 4  # the hull drops the hidden corners
    # a cylinder lying on its side (a log): a 2 x 0.4 m rectangle from above
    log = sdf_world(_world(_model("log", "0 0 0.2 0 1.5707963267948966 0", CYL.replace("0.075", "0.2").replace(
        "<length>1", "<length>2"))), "t", "t.world")  # fmt: skip
    v = np.array(log.polygons[0].vertices)
    assert np.ptp(v[:, 0]) == pytest.approx(2.0) and np.ptp(v[:, 1]) == pytest.approx(0.4, abs=1e-3)


def test_spheres_are_their_widest_section_in_the_band_and_shapes_outside_it_are_dropped() -> None:
    sphere = "<sphere><radius>0.5</radius></sphere>"
    on_floor = _model("ball", "0 0 0.5 0 0 0", sphere)
    overhead = _model("lamp", "5 5 3.0 0 0 0", sphere)  # 2.5-3.5 m up: above the 2 m band
    tile = _model("tile", "2 0 0.002 0 0 0", "<box><size>1 1 0.004</size></box>")  # 0-4 mm: below the band
    sunk = _model("sunk", "-3 0 -0.3 0 0 0", sphere)  # reaches 0.2 m up: a 0.4 m section at the floor's band
    w = sdf_world(_world(on_floor + overhead + tile + sunk), "t", "t.world")
    radii = {c.center: c.radius for c in w.circles}
    assert radii[(0.0, 0.0)] == pytest.approx(0.5)
    assert radii[(-3.0, 0.0)] == pytest.approx(math.sqrt(0.5**2 - 0.31**2))
    assert len(w.circles) == 2 and not w.boxes
    # the bounds: the shapes' extent and the margin (1 m)
    assert w.bounds == pytest.approx((-3 - radii[(-3.0, 0.0)] - 1, -1.5, 1.5, 1.5))


def test_a_saved_state_moves_the_models_as_gazebo_applies_it() -> None:
    state = (
        "<state world_name='default'><model name='c'><pose frame=''>4 -1 0 0 0 0</pose><scale>1 1 1</scale>"
        "</model></state>"
    )
    w = sdf_world(_world(_model("c", "0 0 0 0 0 0", CYL), state), "t", "t.world")
    assert w.circles[0].center == pytest.approx((4.0, -1.0))
    scaled = state.replace("<scale>1 1 1", "<scale>2 2 1")
    with pytest.raises(MapError, match="model 'c'.*scaled"):
        sdf_world(_world(_model("c", "0 0 0 0 0 0", CYL), scaled), "t", "t.world")


def test_geometry_it_cannot_read_is_refused_naming_the_model(tmp_path: pathlib.Path) -> None:
    mesh = "<mesh><uri>model://chair/meshes/chair.dae</uri></mesh>"
    with pytest.raises(MapError, match=r"x\.world: model 'chair' link 'link' collision 'c': mesh geometry"):
        sdf_world(_world(_model("chair", "0 0 0 0 0 0", mesh)), "x", "x.world")
    with pytest.raises(MapError, match="include.*model://sun"):
        sdf_world(_world("<include><uri>model://sun</uri></include>" + _model("c", "0 0 0 0 0 0", CYL)), "x", "x")
    with pytest.raises(MapError, match="not a readable XML"):
        sdf_world("<sdf><world>", "x", "x.world")
    with pytest.raises(MapError, match="no <world>"):
        sdf_world("<robot name='r'/>", "x", "x.world")
    with pytest.raises(MapError, match="no obstacles"):
        sdf_world(_world(GROUND), "x", "x.world")
    with pytest.raises(MapError, match="6 finite numbers"):
        sdf_world(_world(_model("c", "0 0 nan 0 0 0", CYL)), "x", "x.world")
    # a world file is a map wherever a map is taken
    f = tmp_path / "field.world"
    f.write_text(_world(GROUND + _model("c", "1 1 0.5 0 0 0", CYL)))
    w = load_map(str(f))
    assert w.name == "field" and len(w.circles) == 1 and load_sdf_world(f).circles == w.circles


def test_the_pose_rotation_is_yaw_pitch_roll_about_fixed_axes() -> None:
    p = pose_from_values(0, 0, 0, 0.3, -0.2, 1.1)
    cr, sr, cp, sp, cy, sy = (math.cos(0.3), math.sin(0.3), math.cos(-0.2), math.sin(-0.2), math.cos(1.1),
                              math.sin(1.1))  # fmt: skip
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    assert p.rot == pytest.approx(rz @ ry @ rx)
