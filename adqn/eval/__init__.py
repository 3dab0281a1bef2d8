"""The paper's test protocol: 30 committed cases, metrics of section 4.3, Table 2, VPG's metrics."""

# The protocol imports PyBullet itself: import it through the hardware layer first, without its banner.
import hardware.pybullet  # noqa: F401
