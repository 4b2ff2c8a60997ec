"""Periodic orbits of the exact-stick flow: shooting (single and multiple), Floquet
multipliers and the continuation of periodic branches.
"""
