"""Simulated backend of the hardware layer: the Rizon 4, its 2F-85-class gripper and D435-like cameras
in PyBullet (DIRECT mode), built by :func:`hardware.pybullet.cell.build_sim_cell`.

Importing this package imports PyBullet without its start-up banner (see :mod:`hardware.pybullet.quiet`).
"""

from hardware.pybullet.quiet import quiet_native_output

with quiet_native_output():
    import pybullet  # noqa: F401
