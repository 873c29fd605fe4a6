# avalon_ride: optimum over 3 load cases, halfcar-opt 0.2.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle: (and the rebound ratios into its dampers:).
vehicle:
  Kf: 30715.85938250024
  Kr: 23075.640630640297
  Cf: 1785.44229822647
  Cr: 1675.4737887859785
