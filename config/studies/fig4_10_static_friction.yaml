# Figure 4.10: the static friction level of the lower disc shifted by dT_sl, (4.34):
# the whole friction curve moves by dT_sl (T_sl and the Coulomb level T_cl together),
# dissipative as long as T_cl + dT_sl >= 0 (4.35). Varied: dT_sl; computed: the located
# points of the voltage diagram (Hopf B, C; discontinuous folds D, E) and the markers.
#   drill-sim study config/studies/fig4_10_static_friction.yaml --output studies/fig4_10 --plot
name: fig4_10_static_friction
description: Hopf points and folds of the torsional diagram against the static friction level
config: torsional
grid:
  - name: dT_sl
    offset: [T_sl, T_cl]
    values: [-0.03, 0.0, 0.03]
task:
  kind: bifurcation
  voltage_range: [0.0, 6.0]
  markers: [u_Ep, u_s1, u_s2, u_g2]
