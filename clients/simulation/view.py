"""A Meshcat view of the touch world: robot, pad and finger, and the touch path as it is drawn.

Meshcat's page is served by pydrake on localhost and works offline.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, Rgba
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context, DiagramBuilder, EventStatus, LeafSystem
from pydrake.visualization import AddDefaultVisualization

from digitact.service.models import PAD_SURFACE_FRAME

__all__ = ["AddTouchView", "TouchPathDrawer"]

PATH = "/touch_path"


class TouchPathDrawer(LeafSystem):
    """Draws the current stroke's touch points (in the world) as a line, refreshed ``rate_hz`` times a second.

    .. code-block:: yaml

        name: TouchPathDrawer
        input_ports:
        - touch_point_P   # (2,) m in touchpad_surface, NaN when untouched
        - body_poses      # the plant's body_poses output
    """

    def __init__(self, plant, meshcat: Meshcat, *, rate_hz: float = 20.0) -> None:
        super().__init__()
        self._meshcat = meshcat
        surface = plant.GetFrameByName(PAD_SURFACE_FRAME)
        self._pad_index = int(surface.body().index())
        self._X_BS = surface.GetFixedPoseInBodyFrame()
        self._points: list[np.ndarray] = []
        self._was_touching = False
        self.touch_point_input = self.DeclareVectorInputPort("touch_point_P", 2)
        self.body_poses_input = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclarePeriodicPublishEvent(1.0 / rate_hz, 0.0, self._draw)

    def _draw(self, context: Context) -> EventStatus:
        point = self.touch_point_input.Eval(context)
        touching = bool(np.isfinite(point).all())
        if touching:
            if not self._was_touching:
                self._points = []  # a new stroke: start a new path
            X_WS = self.body_poses_input.Eval(context)[self._pad_index] @ self._X_BS
            self._points.append(X_WS @ np.array([point[0], point[1], 0.001]))
            if len(self._points) >= 2:
                self._meshcat.SetLine(PATH, np.array(self._points).T, 4.0, Rgba(0.85, 0.1, 0.1, 1.0))
        self._was_touching = touching
        return EventStatus.Succeeded()


def AddTouchView(builder: DiagramBuilder, systems, meshcat: Meshcat) -> TouchPathDrawer | None:
    """Adds Drake's default visualization of the plant and, when a finger writes, the touch path."""
    AddDefaultVisualization(builder, meshcat)
    if systems.contact_monitor is None:
        return None
    drawer = builder.AddNamedSystem("touch_path", TouchPathDrawer(systems.plant, meshcat))
    builder.Connect(systems.contact_monitor.touch_point_output, drawer.touch_point_input)
    builder.Connect(systems.plant.get_body_poses_output_port(), drawer.body_poses_input)
    return drawer
