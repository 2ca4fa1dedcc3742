"""Harmonic balance of the boom: AFT law evaluation, Newton, continuation, stability, nonlinear modes."""
