"""Mapless navigation: the blank map and its window (the driving itself: tests/node/test_core.py and the BARN end
to end test)."""

from __future__ import annotations

import math

import pytest

from hybridnav.config import ConfigError
from hybridnav.navigation.mapless import blank_world, mapless_window
from hybridnav.planning.costmap import Costmap


def test_the_window_holds_start_and_goal_with_the_margin_and_the_blank_map_is_free() -> None:
    assert mapless_window((1.0, -2.0), (-3.0, 4.0), 2.0) == (-5.0, -4.0, 3.0, 6.0)
    w = blank_world(mapless_window((0.0, 0.0), (10.0, 0.0)))
    assert not (w.boxes or w.circles or w.polygons or w.lines or w.moving) and w.grid is None
    cm = Costmap.from_world(w)
    assert not cm.static_lethal.any() and int(cm.cost.max()) == 0
    for bad in ((math.nan, 0.0), (0.0, math.inf)):
        with pytest.raises(ConfigError, match="finite"):
            mapless_window(bad, (1.0, 1.0))
    with pytest.raises(ConfigError, match="margin > 0"):
        mapless_window((0.0, 0.0), (1.0, 1.0), 0.0)
