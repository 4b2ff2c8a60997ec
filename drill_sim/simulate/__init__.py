"""Integrating the nonsmooth models: the event-driven simulator with exact stick phases,
its Runge-Kutta steppers, the closed-form torsional stick phase, root finding, and the
solve_ivp reference used as a baseline and cross-check.
"""
