"""The kink-aligned grid and RK4, exact stationary statistics, step and accuracy control,
stability checks.
"""
