"""Fixed array layouts of docs/contracts.md: trajectories, ego status, agent rows."""

from __future__ import annotations

#: Future poses of every trajectory (expert, planner output, scoring input).
NUM_POSES: int = 8
#: Seconds between consecutive poses; pose i (0-based) is at t = (i + 1) * POSE_INTERVAL_S.
POSE_INTERVAL_S: float = 0.5
#: Values per pose: (x, y, heading) in the ego frame of the t = 0 pose (metres, radians).
POSE_DIM: int = 3

#: Driving command order in the first four entries of ``ego_status`` (NAVSIM's one-hot).
COMMANDS: tuple[str, ...] = ("left", "straight", "right", "unknown")
#: ``ego_status[COMMAND_SLICE]``: the driving command one-hot.
COMMAND_SLICE = slice(0, len(COMMANDS))
#: ``ego_status[VELOCITY_SLICE]``: ego velocity (vx, vy) in the ego frame, m/s.
VELOCITY_SLICE = slice(4, 6)
#: ``ego_status[ACCELERATION_SLICE]``: ego acceleration (ax, ay) in the ego frame, m/s^2.
ACCELERATION_SLICE = slice(6, 8)
#: Length of ``ego_status``: command one-hot (4), velocity (2), acceleration (2), as NAVSIM's TransFuser.
EGO_STATUS_DIM: int = 8

#: Values per agent box row: (x, y, heading, length, width) in the ego frame.
AGENT_BOX_DIM: int = 5
