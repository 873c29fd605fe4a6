# sldemo: optimum, halfcar-opt 0.2.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle: (and the rebound ratios into its dampers:).
vehicle:
  Kf: 22422.857146427115
  Kr: 16817.142864732396
  Cf: 655.8883454108379
  Cr: 500.000000107231
