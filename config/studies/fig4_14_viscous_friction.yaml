# Figure 4.14: the viscous friction level b_l of the lower disc higher and lower than
# estimated (the friction curves differ at high speed only).
#   drill-sim study config/studies/fig4_14_viscous_friction.yaml --output studies/fig4_14 --plot
name: fig4_14_viscous_friction
description: Hopf points and folds of the torsional diagram against the viscous friction b_l
config: torsional
grid:
  - parameter: b_l
    values: [0.008, 0.0105, 0.014]
task:
  kind: bifurcation
  voltage_range: [0.0, 8.0]
