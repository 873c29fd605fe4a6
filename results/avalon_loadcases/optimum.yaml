# avalon_loadcases: optimum over 5 load cases, halfcar-opt 0.2.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle: (and the rebound ratios into its dampers:).
vehicle:
  Kf: 33246.70312875837
  Kr: 32970.79687794699
  Cf: 3859.995814897389
  Cr: 3308.9847828956217
