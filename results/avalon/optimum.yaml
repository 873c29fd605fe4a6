# avalon: optimum, halfcar-opt 0.2.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle:.
vehicle:
  Kf: 29412.96875105756
  Kr: 21926.031250969038
  Cf: 1587.2326444625517
  Cr: 1346.211442580234
