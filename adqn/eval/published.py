"""Published figures the reports print beside ours: the paper's Table 2 and VPG's hard-case results."""

from __future__ import annotations

# Table 2 of the paper (V-REP, UR5), every column. Our methods map onto its columns: dqn -> DQN,
# grasp-only -> Grasping-Only, vpg -> VPG-Target, adqn -> ADQN (Ours).
PAPER_ROWS = ("Actions", "Objects (of 147)", "Success rate (%)", "Mean time (s)", "Efficiency (per hour)")
PAPER_TABLE2: dict[str, tuple[str, str, str, str, str]] = {
    "Q-Learning": ("8.37 k", "61", "41.5", "14.6", "102 ± 5"),
    "DQN": ("7.59 k", "77", "52.3", "13.9", "135 ± 3"),
    "Grasping-Only": ("7.41 k", "82", "55.7", "13.4", "150 ± 4"),
    "VPG-Target": ("6.57 k", "96", "65.3", "12.8", "183 ± 5"),
    "ADQN (Ours)": ("5.39 k", "133", "90.4", "11.5", "282 ± 3"),
}
PAPER_ADQN = dict(
    zip(("actions", "objects", "success", "time", "hourly"), PAPER_TABLE2["ADQN (Ours)"], strict=True)
)
# VPG's published results on its 11 hard cases: completion, grasp success, action efficiency (%).
VPG_PUBLISHED = (
    ("grasping only (VPG paper)", 40.6, 51.7, 51.7),
    ("push+grasp reactive (VPG paper)", 48.2, 59.0, 46.4),
    ("VPG (VPG paper)", 82.7, 77.2, 60.1),
)
