"""Stability analysis of the model: linear flutter (eigenvalues, p-k) and the nonlinear
response (LCO branches, sweeps)."""
