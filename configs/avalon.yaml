# Toyota Avalon XLE 2015 crossing a road hump: the paper's case on the 4-DOF model
# (unsprung masses on tyre springs). The paper gives no wheel or tyre data: the values
# below are ASSUMPTIONS, typical of a mid-size sedan (front corner heavier: brakes,
# knuckle and driveshaft; radial tyre ~200 kN/m at normal pressure).
model: tyre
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
  muf: 45.0           # kg per corner, ASSUMED
  mur: 40.0           # kg per corner, ASSUMED
  kt: 200000.0        # N/m per tyre, ASSUMED
  ct: 0.0             # N s/m per tyre, ASSUMED (radial tyres damp little)
  contact: unilateral # the tyre only pushes: the wheel may leave the road
  contact_length: 0.18 # m, tyre footprint 2a, ASSUMED (sedan tyre 0.15-0.2 m): the
                       # tyre sees the road's mean over it, not a point

# The car as it is over the hump (docs/model.md, "Where the real car is not linear").
# The paper gives none of these: each is an ASSUMPTION, typical of a mid-size sedan.
# Dampers: rebound 2.5x compression (road cars 2-3: rebound controls the body, soft
# bump lets the wheel ride over), blowing off above 0.2 m/s to 40 % of the low-speed
# slope (road cars 0.1-0.3 m/s, 0.3-0.6). The design's Cf, Cr stay the mean low-speed
# coefficients, so the same numbers mean the same damping at small speeds.
dampers:
  front: {rebound_ratio: 2.5, knee: 0.2, blowoff: 0.4}
  rear: {rebound_ratio: 2.5, knee: 0.2, blowoff: 0.4}
# Bump stops (polyurethane jounce bumpers): touched after 70 mm of compression from
# static ride height (the hump takes the baseline to ~83 mm), progressive rate
# 50 kN/m + 5e7 N/m^3 per corner (1.4 kN at 20 mm into the stop).
bump_stops:
  front: {gap: 0.07, k1: 50000.0, k3: 5.0e7}
  rear: {gap: 0.07, k1: 50000.0, k3: 5.0e7}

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

# The trade-off map: comfort vs suspension travel vs road holding. Epsilon-constraint
# (finds non-convex parts too): minimise a_rms under upper limits on d_max and l_rms
# spread evenly between the anchors, 25 points + 3 anchors.
pareto:
  objectives: [a_rms, d_max, l_rms]
  method: epsilon
  points: 25
