# avalon: optimum, halfcar-opt 0.2.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle: (and the rebound ratios into its dampers:).
vehicle:
  Kf: 29412.968751178836
  Kr: 21926.031252194705
  Cf: 3053.033446005633
  Cr: 2612.1032725116906
