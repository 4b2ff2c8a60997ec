"""Rotating equilibria and their stability: the equilibrium points (4.5, 4.14, 5.2, 5.11),
Lyapunov functions (4.22, 5.7), linear stability, Hopf points, analytic markers and the
equilibrium branches.
"""
