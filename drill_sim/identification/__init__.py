"""Parameter identification: excitation signals (figure 3.13) and the staged
nonlinear least-squares estimation of section 3.3.2.
"""
