# Two synovial-fluid swimmers of equal mass that differ in their drag ratio mu2/mu1: one shared
# drive frequency steers them to goals of opposite sign. Their flips (~0.37 Hz and ~0.35 Hz)
# give the sign patterns ++, +- and --; `swimmer-sim fleet-check config/fleets/pair.yaml`
# reports margin ~0.32, controllable.
fluid: synovial
swimmers:
  - {name: s1, m1: 0.00390625, drag_ratio: 0.1, goal: 0.3}
  - {name: s2, m1: 0.00390625, drag_ratio: 0.5, goal: -0.2}
