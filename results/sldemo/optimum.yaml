# sldemo: optimum, halfcar-opt 0.1.0.
# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle:.
vehicle:
  Kf: 22422.857146427188
  Kr: 16817.14286470886
  Cf: 655.8871418333912
  Cr: 500.00000010723045
