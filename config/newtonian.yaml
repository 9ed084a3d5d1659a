# sim_node (and steer_node) parameters: Newtonian (linear) drag, eta(v) = v.
# By the scallop theorem the zero-Reynolds net displacement per cycle is 0; at finite mass it
# stays at rounding level for linear drag.
# Run: ros2 run swimmer_sim sim_node --ros-args --params-file config/newtonian.yaml
/**:
  ros__parameters:
    fluid: newtonian
    m1: 0.00390625            # kg (2^-8)
    mass_ratio: 10.0          # m2 / m1
    mu1: 1.0                  # drag coefficient of body 1
    drag_ratio: 0.1           # mu2 / mu1
    amplitude: 1.0            # m, stroke length
    contraction_ratio: 0.2    # contraction time / expansion time
    max_frequency: 100.0      # Hz, commands above are refused
    publish_clock: true
    drive_frequency: 1.0      # Hz; 0 = at rest
    publish_rate: 100.0       # Hz of simulation time
    real_time_factor: 1.0
