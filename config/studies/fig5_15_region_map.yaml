# Figure 5.15: the (voltage, added mass) plane of the full model (5.1) with the mass
# Delta m at d_Delta = 0.1 m (5.15). At each point the rig is simulated from rest
# (60 s settle, 30 s classified as the experiment classifies a step) and the rotating
# equilibrium's local stability is computed: the thesis's figure shows where the
# equilibria are unstable (between the Hopf points), this map also what the rig does
# there (stuck, stick-slip, steady rotation or whirl). Coarse: 11 x 10 points.
#   drill-sim study config/studies/fig5_15_region_map.yaml --output studies/fig5_15 --plot
name: fig5_15_region_map
description: steady-state class and equilibrium stability over voltage and added mass
config: full
grid:
  - parameter: added_mass
    range: [0.0, 5.0, 11]
  - parameter: u
    range: [0.5, 5.0, 10]
task:
  kind: steady_state
  settle: 60.0
  record: 30.0
  whirl_radius: 1.0e-3
