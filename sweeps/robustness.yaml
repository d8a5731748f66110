# Robustness curves (issue 18 item 4; the paper has none): the four Table 3 rows' trained checkpoints (from
# the ablation-unc study's finished cells, seed 0, or --checkpoint ROW=PATH) scored on copies of navtest in
# which one degradation kind at one severity is forced on every scene. The copies keep the world, tokens
# and scoring scenes (tests/scenes/test_degradation_override.py), so a curve's change is the images' alone.
# Run: `make robustness PROFILE=cpu` (after `make ablation-unc`), or
#      `superad robustness sweeps/robustness.yaml --profile cpu --docs docs/results`.
study: robustness
source_study: ablation-unc
description: >-
  EPDMS, DAC and ECE (drivable-probability calibration) against degradation severity, per kind, for the
  Table 3 rows on severity-swept copies of navtest.
rows: [bev, bev_vector_unc, bev_seg_unc, full]
seed: 0
split: navtest
kinds: [fog, rain, night, glare]
severities: [0.0, 0.25, 0.5, 0.75, 1.0]
metrics: [EPDMS, DAC, ECE]
profiles:
  smoke:
    kinds: [fog, night]
    severities: [0.0, 1.0]
