"""Simulated backend of the hardware layer: the Rizon 4, its 2F-85-class gripper and D435-like cameras
in PyBullet (DIRECT mode), built by :func:`hardware.pybullet.cell.build_sim_cell`."""
