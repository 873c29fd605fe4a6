# avalon_paper: optimum, halfcar-opt 0.2.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle: (and the rebound ratios into its dampers:).
vehicle:
  Kf: 29412.96875084814
  Kr: 21926.03125085398
  Cf: 1851.0862069927164
  Cr: 1241.5282341265752
