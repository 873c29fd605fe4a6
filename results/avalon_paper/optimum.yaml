# avalon_paper: optimum, halfcar-opt 0.1.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle:.
vehicle:
  Kf: 29412.96875084735
  Kr: 21926.031250858527
  Cf: 1852.643462929072
  Cr: 1244.4093824665567
