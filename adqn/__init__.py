"""ADQN: Attention-DQN grasping in clutter with shift and grasp actions."""

__version__ = "0.1.0"
