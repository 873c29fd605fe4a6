# avalon: optimum, halfcar-opt 0.1.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle:.
vehicle:
  Kf: 29412.968751057226
  Kr: 21926.03125097028
  Cf: 1587.9144553959154
  Cr: 1346.7514132804095
