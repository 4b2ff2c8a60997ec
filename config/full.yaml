# Full configuration: x/y constraints released, lower disc rotates and whirls,
# 20.5 N normal force on the brake, ondina oil 68. Thesis table 5.1, model (5.1).
# ROS 2 parameter-file layout: the plant node reads this file as it is.
/**:
  ros__parameters:
    model: full
    # friction laws: names registered in drill_sim/model/friction.py
    friction_law: stribeck        # lower: stribeck (4.2) | coulomb | coulomb_viscous | neural (3.5)
    upper_friction_law: asymmetric  # upper: asymmetric Coulomb + viscous (3.26)
    # neural (3.5): T_cl(w) = T_sl + sum nn_T[i] tanh(nn_w[i] |w|) + b_l |w|, e.g.
    #   nn_T: [-0.23, 0.0]        # N m
    #   nn_w: [0.9, 1.0]          # s / rad
    lateral_fixed: false          # start with the x/y constraints released
    # upper part (3.25), (3.28)
    J_u: 0.4765                   # kg m^2
    k_m: 4.3228                   # N m / V
    T_su: 0.37975                 # N m
    dT_su: -0.00575               # N m
    b_u: 2.4245                   # N m s / rad
    db_u: -0.0084                 # N m s / rad
    # string, lower disc and lateral dynamics (3.37), (3.38)
    k_theta: 0.0775               # N m / rad
    J_C: 0.0412                   # kg m^2, about the centre of mass
    e: 0.00489                    # m, mass-centre eccentricity
    m_r: 9.9137                   # kg, rotating mass
    m_t: 3.3202                   # kg, translating (non-rotating) mass
    k_lat: 2974.25                # N / m, lateral stiffness k
    b_lat: 25.0                   # N s / m, lateral damping b
    # lower friction, Stribeck law (4.2)
    T_sl: 0.2781                  # N m
    T_cl: 0.0473                  # N m
    omega_sl: 1.4302              # rad / s
    delta_sl: 2.0575              # -
    b_l: 0.0105                   # N m s / rad
    # bearing part of the lower friction (3.34) and brake radius (4.3.1)
    T_sla: 0.0171                 # N m
    b_la: 0.0092                  # N m s / rad
    r_brake: 0.042                # m
    # extra unbalance (5.15); measured cases (5.16): 0.6032 kg at 0.1085 m, 1.2152 kg at 0.0898 m
    added_mass: 0.0               # kg
    added_mass_radius: 0.1        # m
    voltage_limit: 5.0            # V, amplifier range [-5 V, 5 V]
    # sensors (3.1)
    encoder_counts_upper: 54934.25605536332  # 4*1000*3969/289 exactly (whole motor pulses)
    encoder_counts_lower: 40000.0   # 4 * 10000 counts per lower-disc revolution
    lvdt_noise_std: 2.0e-5        # m
    brake_force_noise_std: 0.0    # N
    sensor_seed: 0
