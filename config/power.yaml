# sim_node (and steer_node) parameters: power-law (Ostwald-de Waele) drag,
# eta(v) = sign(v) |v|^beta, shear thinning with beta = 0.5. Zero net motion at zero Reynolds
# number (scallop theorem); at m1 = 2^-8 kg inertia gives some.
# Run: ros2 run swimmer_sim sim_node --ros-args --params-file config/power.yaml
/**:
  ros__parameters:
    fluid: power
    beta: 0.5                 # flow index (> 0)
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
