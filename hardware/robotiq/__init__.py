"""Real Robotiq 2F-85 backend over Modbus RTU (pymodbus, the optional extra ``real``, imported lazily).

Import the backend from its module: ``hardware.robotiq.gripper.RobotiqGripper``; the register map and
unit scaling live in ``hardware.robotiq.registers``.
"""
