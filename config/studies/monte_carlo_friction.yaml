# How certain are the bifurcation points? The friction parameters drawn from the normal
# distribution the estimator gives (its values and the covariance of its standard
# errors and correlations) for a virtual-rig record (docs/studies.md says how
# virtual_rig_friction_estimate.json was made), and the diagram's points computed for
# each draw.
#   drill-sim study config/studies/monte_carlo_friction.yaml --output studies/mc --plot
name: monte_carlo_friction
description: spread of fold E and the Hopf points from the friction estimate's covariance
config: torsional
samples:
  n: 12
  seed: 13
  normal:
    estimate: virtual_rig_friction_estimate.json
task:
  kind: bifurcation
  voltage_range: [0.0, 4.2]
