# avalon_loadcases: optimum over 5 load cases, halfcar-opt 0.2.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle: (and the rebound ratios into its dampers:).
vehicle:
  Kf: 33246.70312875798
  Kr: 32970.796877953304
  Cf: 3861.260309608477
  Cr: 3309.9753406124273
