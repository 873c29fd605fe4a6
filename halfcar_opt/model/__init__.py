"""The vehicle (rigid and tyre models), road inputs, seats and ISO 2631-1 weightings, the
metrics.
"""
