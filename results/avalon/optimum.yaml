# avalon: optimum, halfcar-opt 0.2.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle: (and the rebound ratios into its dampers:).
vehicle:
  Kf: 29412.968751176355
  Kr: 21926.031252197492
  Cf: 3046.5155170975536
  Cr: 2606.695112633227
