"""The task library: reusable task maps σ = h(x) with symbolic parameters.

Installed as :mod:`nspi_sym.tasks`. Every constructor takes the system (and, for a composed
system, which agents) and returns a :class:`nspi_sym.Task` whose numbers (obstacle centre,
goal, desired distance...) are named parameters, changeable without re-deriving. The robot
tasks (:mod:`.frames`, :mod:`.collision`, :mod:`.joint_space`, :mod:`.whole_body`, :mod:`.contacts`) take a system built by
:meth:`nspi_sym.robots.Robot.system` and reach the robot through ``system.robot``.

Imports only the core (:mod:`nspi_sym.system`, :mod:`nspi_sym.task`, :mod:`nspi_sym.params`,
:mod:`nspi_sym.errors`): a task is maths, independent of any controller.
"""

from .activation import hard_activation, smooth_activation
from .arm import end_effector_position, joint_centering, link_point_obstacle
from .collision import collision_distance
from .contacts import contact_frames, support_center, support_polygon
from .frames import frame_orientation, frame_position, relative_position
from .heading import heading
from .joint_space import joint_limits, posture
from .obstacle import obstacle_distance
from .position import centroid, position
from .spacing import formation_offsets, half_squared_distance, neighbour_offsets
from .whole_body import base_orientation, center_of_mass

__all__ = [
    "base_orientation",
    "center_of_mass",
    "centroid",
    "collision_distance",
    "contact_frames",
    "end_effector_position",
    "formation_offsets",
    "frame_orientation",
    "frame_position",
    "half_squared_distance",
    "hard_activation",
    "heading",
    "joint_centering",
    "joint_limits",
    "link_point_obstacle",
    "neighbour_offsets",
    "obstacle_distance",
    "position",
    "posture",
    "relative_position",
    "smooth_activation",
    "support_center",
    "support_polygon",
]
