# avalon: optimum, halfcar-opt 0.2.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle: (and the rebound ratios into its dampers:).
vehicle:
  Kf: 29412.968751178534
  Kr: 21926.03125220157
  Cf: 3046.5155171253355
  Cr: 2606.695112476357
