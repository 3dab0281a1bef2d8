"""The paper's test protocol: 30 committed cases, metrics of section 4.3, Table 2, VPG's metrics."""
