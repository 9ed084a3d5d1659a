# Three synovial-fluid swimmers of equal mass, steered by one shared drive frequency:
# s1 and s2 differ in their drag ratio mu2/mu1 (as in pair.yaml), s3 in its stroke timing
# (contraction_ratio 0.5 instead of 0.2), which moves its flip from ~0.37 Hz to ~0.60 Hz.
# Their steps per cycle take the sign patterns +++, +-+, --+ and --- and positively span R^3:
# `swimmer-sim fleet-check config/fleets/trio.yaml` reports margin ~0.17, controllable.
fluid: synovial
swimmers:
  - {name: s1, m1: 0.00390625, drag_ratio: 0.1, goal: -0.1}
  - {name: s2, m1: 0.00390625, drag_ratio: 0.5, goal: -0.3}
  - {name: s3, m1: 0.00390625, drag_ratio: 0.1, contraction_ratio: 0.5, goal: 0.1}
