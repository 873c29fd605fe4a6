# avalon_loadcases: optimum over 5 load cases, halfcar-opt 0.2.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle:.
vehicle:
  Kf: 33246.703129039844
  Kr: 32970.79687803082
  Cf: 2334.607284579777
  Cr: 1876.9393923686428
