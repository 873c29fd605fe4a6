# avalon_ride_cg: optimum over 3 load cases, halfcar-opt 0.2.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle:.
vehicle:
  Kf: 30715.859383602823
  Kr: 23075.640631650385
  Cf: 2516.2171164046003
  Cr: 2511.7774187468735
