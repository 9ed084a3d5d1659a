# An uncontrollable fleet: two synovial-fluid swimmers that differ only in their stroke timing,
# one the time reverse of the other (contraction/expansion 0.2 and 5). On the periodic orbit
# every frequency moves them by exactly opposite steps, d_2(f) = -d_1(f), so their vectors span
# one line: `swimmer-sim fleet-check config/fleets/mirrored_pair.yaml` reports margin 0 (up to
# solver noise), NOT controllable, unreachable direction (0.71, 0.71). Goals on the line
# (x_2 = -x_1) are reachable; any others are not.
fluid: synovial
swimmers:
  - {name: s1, m1: 0.00390625, contraction_ratio: 0.2, goal: 0.2}
  - {name: s2, m1: 0.00390625, contraction_ratio: 5.0, goal: -0.2}
