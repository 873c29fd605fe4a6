# MathWorks' Simulink half-car suspension example (sldemo_suspn) parameters, rigid
# 2-DOF model: a 0.01 m road step at 5 s and a 100 N m pitch moment at 3 s.
# The example gives no speed; 10 m/s (36 km/h) is our choice, which puts the rear
# wheel on the step 0.21 s after the front.
model: rigid
# timeseries.csv: one row per 10 ms, plus the road's kinks and each column's extremes
# (the peaks), so the shipped bundles stay small; leave it out for every sample
series_interval: 0.01

vehicle:
  mass: 1200.0        # kg
  Iyy: 2100.0         # kg m^2
  Lf: 0.9             # m
  Lr: 1.2             # m
  Kf: 28000.0         # N/m per corner
  Kr: 21000.0         # N/m per corner
  Cf: 2500.0          # N s/m per corner
  Cr: 2000.0          # N s/m per corner

road:
  kind: step
  height: 0.01        # m
  ramp: 0.05          # m; a true step would be a Dirac in road velocity
  speed: 10.0         # m/s
  t_start: 5.0        # s

moment:
  M0: 100.0           # N m, nose down
  t_on: 3.0           # s

scenario:
  T: 10.0             # s
  dt: auto            # RK4 step: the coarsest with every metric in use within tol
