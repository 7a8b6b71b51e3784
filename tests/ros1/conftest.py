from __future__ import annotations

from ros1_helpers import roscore  # noqa: F401 - the fixture, for every ROS 1 test module
