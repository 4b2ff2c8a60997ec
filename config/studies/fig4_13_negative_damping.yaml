# Figure 4.13: the negative damping of the lower friction (the Stribeck drop from T_sl
# to the Coulomb level T_cl) higher and lower than estimated, with T_sl kept: a lower
# T_cl is a deeper drop, more negative damping. The Hopf points B, C stay near the same
# voltages (as the thesis arranges), fold E and the bound u_g2 move.
#   drill-sim study config/studies/fig4_13_negative_damping.yaml --output studies/fig4_13 --plot
name: fig4_13_negative_damping
description: Hopf points and folds of the torsional diagram against the negative damping (T_cl)
config: torsional
grid:
  - parameter: T_cl
    values: [0.03, 0.0473, 0.065]
task:
  kind: bifurcation
  voltage_range: [0.0, 7.0]
