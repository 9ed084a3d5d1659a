# sim_node and steer_node together: steering the synovial-fluid swimmer by its drive frequency.
# Synovial fluid (bovine/human), Pan 2014 (paper, Table 1), m1 = 2^-8 kg: frequencies below
# ~0.37 Hz move it forward (at most ~4 cm per cycle), above it backward (up to ~0.5 m per
# cycle at a few Hz).
# Run both with this file:
#   ros2 run swimmer_sim sim_node --ros-args --params-file config/steer_synovial.yaml
#   ros2 run swimmer_sim steer_node --ros-args --params-file config/steer_synovial.yaml
#   ros2 topic pub --once goal std_msgs/msg/Float64 "{data: 0.5}"
# Integers are accepted for doubles (10 is stored as 10.0).
/**:
  ros__parameters:
    # swimmer and fluid (both nodes)
    fluid: synovial
    m1: 0.00390625            # kg (2^-8)
    mass_ratio: 10.0          # m2 / m1
    mu1: 1.0                  # drag coefficient of body 1
    drag_ratio: 0.1           # mu2 / mu1
    amplitude: 1.0            # m, stroke length
    contraction_ratio: 0.2    # contraction time / expansion time
    max_frequency: 5.0        # Hz: sim_node refuses more, steer_node maps up to it
    # sim_node
    drive_frequency: 0.0      # Hz, at rest until steer_node drives
    publish_rate: 50.0        # Hz of simulation time
    real_time_factor: 1.0
    publish_clock: true
    # steer_node
    goal: .nan                # m; .nan = none until a message on the goal topic
    tolerance: 0.03           # m
    hysteresis: 0.02          # m
    min_frequency: 0.01       # Hz, low end of the direction map
    map_samples: 24.0         # log-spaced frequencies of the map before refinement
    rest_speed: 0.001         # m/s
    rest_time: 0.1            # s of simulation time
    max_cycle_map_slope: 0.5
    status_rate: 2.0          # Hz (wall clock)
