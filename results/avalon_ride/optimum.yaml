# avalon_ride: optimum over 3 load cases, halfcar-opt 0.2.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle: (and the rebound ratios into its dampers:).
vehicle:
  Kf: 30715.859382499562
  Kr: 23075.640630640573
  Cf: 1785.4422980959828
  Cr: 1675.4737879214183
