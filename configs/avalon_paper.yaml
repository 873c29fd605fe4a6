# Toyota Avalon XLE 2015 crossing a road hump: exactly the seed paper's case, on the
# paper's own 2-DOF model (massless wheels), with docs/model.md's sign corrections.
model: rigid
# timeseries.csv: one row per 10 ms, plus the road's kinks and each column's extremes
# (the peaks), so the shipped bundles stay small; leave it out for every sample
series_interval: 0.01

vehicle:
  mass: 1570.0        # kg, sprung body
  Iyy: 2730.0         # kg m^2, pitch inertia
  Lf: 1.23            # m, CG to front axle
  Lr: 1.65            # m, CG to rear axle
  Kf: 36400.0         # N/m per corner
  Kr: 27300.0         # N/m per corner
  Cf: 3250.0          # N s/m per corner
  Cr: 2600.0          # N s/m per corner

road:
  kind: circular_hump
  length: 0.9         # m chord (UK Road Humps Regulations)
  height: 0.1         # m
  speed: 4.166666666666667   # m/s = 15 km/h
  t_start: 6.0        # s, front wheel reaches the hump

moment:
  M0: 133.0           # N m, nose down, from the car pulling away
  t_on: 3.0           # s

scenario:
  T: 10.0             # s
  dt: auto            # RK4 step: the coarsest with every metric in use within tol
  tol: 1.0e-4         # relative discretisation error (estimated by step doubling)

# The design problem: docs/model.md's default (equal weights on a_rms, l_rms, d_max, each
# normalised by the vehicle's own design; d_max <= 0.10 m; static deflection <= 0.15 m).
optimize:
  weights: {a_rms: 0.3333333333333333, l_rms: 0.3333333333333333, d_max: 0.3333333333333333}
  bounds:
    Kf: [15000.0, 80000.0]
    Kr: [15000.0, 80000.0]
    Cf: [500.0, 8000.0]
    Cr: [500.0, 8000.0]
  constraints:
    d_max: {max: 0.10}
    static_defl_f: {max: 0.15}
    static_defl_r: {max: 0.15}
