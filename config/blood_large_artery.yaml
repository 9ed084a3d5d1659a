# sim_node (and steer_node) parameters, Carreau-Yasuda fluid of the paper's Table 1:
# Blood (large artery), Attia et al. 2020.
#   eta0 = 0.161 Pa s, eta_inf = 0.00345 Pa s, lambda = 39.418 s, a = 2.0, n = 0.48.
# Driven at a period of about lambda, where the paper's Carreau-Yasuda net motion is largest.
# Run: ros2 run swimmer_sim sim_node --ros-args --params-file config/blood_large_artery.yaml
# Integers are accepted for doubles (10 is stored as 10.0).
/**:
  ros__parameters:
    fluid: blood_large_artery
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
    drive_frequency: 0.02537  # Hz (period ~ lambda); 0 = at rest
    publish_rate: 100.0       # Hz of simulation time
    real_time_factor: 10.0    # a cycle takes 3.94 wall s
