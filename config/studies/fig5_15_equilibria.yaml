# Figure 5.15 from the equilibria alone: where the rotating equilibrium of the full
# model is stable or unstable over voltage and added mass (no simulation; milliseconds
# per point, so the map can be fine).
#   drill-sim study config/studies/fig5_15_equilibria.yaml --output studies/fig5_15_eq --plot
name: fig5_15_equilibria
description: local stability of the rotating equilibrium over voltage and added mass
config: full
grid:
  - parameter: added_mass
    range: [0.0, 5.0, 21]
  - parameter: u
    range: [0.05, 5.0, 100]
task:
  kind: quantity
  quantities: [u_Ep, u_s1, u_s2]
