"""Training and evaluation environment on the simulated cell: objects, scenes, arrangements and facts.

- ``objects``: the object library (PyBullet's random URDFs, VPG's toy blocks, procedural blocks).
- ``scene``: scenes as JSON, loaded into and captured from a PyBullet client.
- ``world``: the table and the bin for scene work.
- ``arrangements``: seeded generators of clutter, adhesive rows and stacks.
- ``vpg_import``: VPG's hard test cases as scenes.
- ``facts``: privileged simulator facts for rewards and evaluation.
"""

# Imports PyBullet before any module of this package does, without the banner its C extension prints.
import hardware.pybullet  # noqa: F401
