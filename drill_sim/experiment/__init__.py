"""Bifurcation experiments as data: sweep plans, step classification and the analysis of
records (bags as arrays).
"""
