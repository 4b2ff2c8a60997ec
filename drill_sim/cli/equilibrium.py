"""``drill-sim equilibrium``: the rotating equilibria (4.5)/(5.3) and the rest set at a
voltage."""

from __future__ import annotations

import argparse
import sys

from drill_sim.cli.common import add_config, load_config, parse_float
from drill_sim.model.inputs import check_voltage


def add_parser(sub) -> None:
    eq = sub.add_parser("equilibrium", help="rotating equilibria at a voltage (4.5)/(5.3)")
    add_config(eq)
    eq.add_argument("--voltage", required=True, help="V")
    eq.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    # imported here, not at the top: only this command and bifurcation need the
    # equilibrium analysis
    from drill_sim.equilibria.points import equilibria, equilibrium_set

    params = load_config(args)
    u = check_voltage(parse_float(args.voltage, "--voltage"), "--voltage")
    limit = params.voltage_limit
    if abs(u) > limit:
        print(f"drill-sim: warning: --voltage {u:g} V saturated at +-{limit:g} V as the "
              "amplifier does", file=sys.stderr)
        u = max(-limit, min(limit, u))
    print(f"u_Ep = {params.u_Ep:.6f} V, u_En = {params.u_En:.6f} V (4.7), (4.11)")
    rest = equilibrium_set(params, u)
    if rest is not None:
        print(f"at rest: alpha in [{rest.alpha_min:.6f}, {rest.alpha_max:.6f}] rad (4.14)")
    for eq in equilibria(params, u):
        print(f"omega_eq = {eq.omega:.6f} rad/s, alpha_eq = {eq.alpha:.6f} rad, "
              f"x_eq = {eq.x:.6e} m, y_eq = {eq.y:.6e} m, r_eq = {eq.r:.6e} m")
    return 0
