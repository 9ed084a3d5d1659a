# sim_node (and steer_node) parameters, Carreau-Yasuda fluid of the paper's Table 1:
# Synovial fluid (bovine/human), Pan 2014.
#   eta0 = 3.4 Pa s, eta_inf = 0.02 Pa s, lambda = 5.395 s, a = 4.775, n = 0.47.
# Driven at a period of about lambda, where the paper's Carreau-Yasuda net motion is largest.
# Run: ros2 run swimmer_sim sim_node --ros-args --params-file config/synovial.yaml
# Integers are accepted for doubles (10 is stored as 10.0).
/**:
  ros__parameters:
    fluid: synovial
    # Carreau-Yasuda overrides of the preset (.nan = the preset's value):
    eta0: .nan                # Pa s
    eta_inf: .nan             # Pa s
    lam: .nan                 # s
    a: .nan
    n: .nan
    m1: 0.00390625            # kg (2^-8)
    mass_ratio: 10.0          # m2 / m1
    mu1: 1.0                  # drag coefficient of body 1
    drag_ratio: 0.1           # mu2 / mu1
    amplitude: 1.0            # m, stroke length
    contraction_ratio: 0.2    # contraction time / expansion time
    max_frequency: 100.0      # Hz, commands above are refused
    publish_clock: true
    drive_frequency: 0.1854   # Hz (period ~ lambda); 0 = at rest
    publish_rate: 100.0       # Hz of simulation time
    real_time_factor: 1.0
