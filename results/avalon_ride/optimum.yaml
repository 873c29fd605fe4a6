# avalon_ride: optimum over 3 load cases, halfcar-opt 0.2.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle: (and the rebound ratios into its dampers:).
vehicle:
  Kf: 30715.859382500068
  Kr: 23075.640630640235
  Cf: 1785.4333935323446
  Cr: 1675.4660116140485
