# avalon_ride_cg: optimum over 3 load cases, halfcar-opt 0.2.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle: (and the rebound ratios into its dampers:).
vehicle:
  Kf: 30715.859383602827
  Kr: 23075.64063165038
  Cf: 2516.2171164031984
  Cr: 2511.77741874593
