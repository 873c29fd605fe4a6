# avalon_ride_cg: optimum over 3 load cases, halfcar-opt 0.2.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle: (and the rebound ratios into its dampers:).
vehicle:
  Kf: 30715.859383604977
  Kr: 23075.64063165496
  Cf: 2516.348385972091
  Cr: 2511.8663021381058
