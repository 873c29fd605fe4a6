"""A study over 1..S scenarios (load cases), its evaluations and optimum, Pareto plans and
sweeps.
"""
