"""Plants beyond the design model: a MuJoCo model as what the controller's input drives.

* :mod:`.mujoco`: :class:`MujocoPlant`, any MuJoCo model (MJCF, URDF, ``mujoco.MjSpec``) stepped
  with the :class:`nspi_sym.plant.Plant` protocol, its state and input mapped by joint name;
* :mod:`.mjspec`: building its model: loading MJCF or URDF, locking joints, obstacles, a ground,
  a free joint, collision spheres, torque motors and gravity compensation;
* :mod:`.panda`: :func:`panda_plant`, the Franka Panda of panda-reach with MuJoCo Menagerie's
  joint properties (``"menagerie"``) or the controller's own (``"design"``).

``mujoco`` is an optional dependency (``pip install 'nspi_sym[mujoco]'``); without it the
classes raise a :class:`nspi_sym.errors.ConfigError` when built.

This subpackage imports only the core (:mod:`nspi_sym.plant`, :mod:`nspi_sym.system`),
:mod:`nspi_sym.robots`, :mod:`nspi_sym.codegen` and :mod:`nspi_sym.errors`.
"""

from .mjspec import add_box, add_floor, add_free_joint, add_motors, add_spheres, load_spec, lock_joints, urdf_xml
from .mujoco import MujocoPlant
from .panda import JOINT_PROPERTIES, panda_plant

__all__ = [
    "JOINT_PROPERTIES",
    "MujocoPlant",
    "add_box",
    "add_floor",
    "add_free_joint",
    "add_motors",
    "add_spheres",
    "load_spec",
    "lock_joints",
    "panda_plant",
    "urdf_xml",
]
