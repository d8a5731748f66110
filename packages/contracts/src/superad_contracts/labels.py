"""The class and label tables of docs/contracts.md: index = the integer stored in the arrays."""

from __future__ import annotations

#: BEV semantic classes (TransFuser's 7); index = value in ``bev_semantic`` and channel of ``seg_mu``.
#: Later classes paint over earlier ones when the raster is drawn.
BEV_CLASSES: tuple[str, ...] = (
    "background",
    "road",
    "walkway",
    "centerline",
    "static_object",
    "vehicle",
    "pedestrian",
)
#: K, the number of BEV classes.
NUM_BEV_CLASSES: int = len(BEV_CLASSES)
#: The drivable group: class indices whose probabilities sum to p_pos (road and centerline).
DRIVABLE_CLASSES: tuple[int, ...] = (BEV_CLASSES.index("road"), BEV_CLASSES.index("centerline"))

#: Agent label values in ``agent_labels`` (padding rows hold 0 and are masked out).
AGENT_LABELS: tuple[str, ...] = ("vehicle", "pedestrian")
#: Map element label values in ``map_labels``.
MAP_LABELS: tuple[str, ...] = ("road_boundary", "lane_divider")
