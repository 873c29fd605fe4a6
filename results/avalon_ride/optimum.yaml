# avalon_ride: optimum over 3 load cases, halfcar-opt 0.2.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle:.
vehicle:
  Kf: 30715.859382500203
  Kr: 23075.640630640304
  Cf: 1785.4423227729583
  Cr: 1675.4736955596934
