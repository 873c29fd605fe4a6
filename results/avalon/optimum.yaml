# avalon: optimum, halfcar-opt 0.2.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle: (and the rebound ratios into its dampers:).
vehicle:
  Kf: 29412.968751178832
  Kr: 21926.0312521947
  Cf: 3053.033448736225
  Cr: 2612.103278100682
