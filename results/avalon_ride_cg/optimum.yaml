# avalon_ride_cg: optimum over 3 load cases, halfcar-opt 0.2.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle: (and the rebound ratios into its dampers:).
vehicle:
  Kf: 30715.85938360589
  Kr: 23075.640631655428
  Cf: 2516.3483813293624
  Cr: 2511.8662989836016
