"""Hardware layer: device roles (Arm, Gripper, RGBDCamera), the Cell, kinematics and motion.

Backends live in sub-packages: ``hardware.pybullet`` (simulation) and ``hardware.flexiv``,
``hardware.realsense``, ``hardware.robotiq`` (real devices, vendor SDKs imported lazily).
"""
