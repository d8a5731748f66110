# "Ours": segmentation uncertainty (S_safe scoring) + lane-following regularization.
variant:
  seg_uncertainty: true
  vector_map: false
  lane_regularization: true
planner:
  scoring:
    mode: seg
