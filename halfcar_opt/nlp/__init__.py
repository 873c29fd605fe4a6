"""The design NLP: shooting blocks, the problem and its row layout, the solution, KKT
sensitivities.
"""
