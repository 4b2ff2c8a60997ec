# Control laws of the controller node (drill_sim/control/laws.py) and their tunables.
# ROS 2 parameter-file layout: nested keys are the node's parameter names (pi_speed.kp),
# changeable at run time; `drill-sim simulate --controller NAME` reads the same file.
# Tuned on config/torsional.yaml (voltage_limit 5 V, the rig's encoders at 1 kHz) for a
# start from rest to 5 rad/s without stick-slip: docs/control.md.
/**:
  ros__parameters:
    controller: soft_torque     # the law run unless another is asked for
    period: 0.001               # s, control period (answers every round(period * rate)-th sample)
    pi_speed:                   # PI on the upper-disc speed, tuned as an absorber (docs/control.md)
      setpoint: 5.0             # rad/s
      ramp: 1.0                 # rad/s^2, set-point ramp (0: step)
      kp: -0.454                # V s/rad, < 0: cancels most of the back-EMF damping b_u
      weight: 0.0               # set-point weight of kp (0: the set-point acts through ki)
      ki: 0.2                   # V/rad, J_u w_s^2 / k_m: top resonance at the string's mode
      cutoff_hz: 20.0           # Hz, low-pass of the speed estimate
    soft_torque:                # soft torque (Jansen & van den Steen 1995)
      setpoint: 5.0             # rad/s
      ramp: 0.0                 # rad/s^2 (0: step)
      kp: 1.0                   # V s/rad
      ki: 0.5                   # V/rad
      impedance: 0.06           # N m s/rad, ~ sqrt(k_theta J_l) = 0.057 (matched)
      k_theta: 0.0775           # N m/rad, string stiffness (table 4.1)
      hp_hz: 0.05               # Hz, high-pass cut-off of the torque feedback
      cutoff_hz: 20.0           # Hz, low-pass of the speed estimate
