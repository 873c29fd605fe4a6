# Toyota Avalon XLE 2015, 4-DOF model: the suspension chosen for RIDE COMFORT AS THE
# STANDARDS MEASURE IT. Comfort is ISO 2631-1's: the Wk-weighted RMS acceleration and the
# vibration dose value at the driver's seat (not the plain RMS at the CG), on the road
# hump and on ISO 8608 random roads (class B at highway speed, class C on a country
# road). The wheel and tyre data are the ASSUMPTIONS of configs/avalon.yaml.
name: avalon_ride
model: tyre
# timeseries.csv: one row per 10 ms, plus the road's kinks and each column's extremes
# (the peaks), so the shipped bundles stay small; leave it out for every sample
series_interval: 0.01

vehicle:                  # curb vehicle (sprung body without occupants)
  mass: 1570.0            # kg
  Iyy: 2730.0             # kg m^2
  Lf: 1.23                # m, CG to front axle
  Lr: 1.65                # m, CG to rear axle (wheelbase 2.88 m)
  Kf: 36400.0             # N/m per corner
  Kr: 27300.0
  Cf: 3250.0              # N s/m per corner
  Cr: 2600.0
  muf: 45.0               # kg per corner, ASSUMED
  mur: 40.0
  kt: 200000.0            # N/m per tyre, ASSUMED
  ct: 0.0
  contact: linear         # the linear tyre (the ride study is not yet the real car: its
                          # random roads under a footprint are too slow to simulate
                          # exactly, see the README's Limitations)

# Seats, x ahead of the curb CG (ASSUMED, as configs/avalon_loadcases.yaml: front hip
# points 1.35 m behind the front axle, the rear bench 2.25 m). The first seat's metrics
# are a_wz, vdv, ...; the rear passenger's a_wz@rear, vdv@rear, ...
seats:
  - {name: driver, x: -0.12}
  - {name: rear, x: -1.02}

payloads:
  driver:
    - {name: driver, mass: 75.0, x: -0.12}

road:                     # the hump of the single-event study
  kind: circular_hump
  length: 0.9             # m chord
  height: 0.1             # m
  speed: 4.166666666666667   # 15 km/h
  t_start: 6.0            # s

moment:                   # pulling away (the hump case); none on the open road
  M0: 133.0
  t_on: 3.0

scenario:
  T: 10.0
  dt: auto
  tol: 1.0e-4

# On the random roads the fade-in from a flat start lasts two periods of the body's
# bounce (a quicker one is a ramp onto the road's long waves, whose transient biases the
# run's peaks and VDV; the exact RMS values are not affected).
scenarios:
  - name: hump_15kmh          # a shock: crest factor > 9, judged by the VDV
    payload: driver
  - name: B_100kmh            # motorway, ISO 8608 class B ("good")
    payload: driver
    road: {kind: iso8608, class: B, speed: 27.77777777777778, seed: 1, fade: 50.0}
    moment: {M0: 0.0}
    T: 10.0
  - name: C_60kmh             # country road, class C ("average")
    payload: driver
    road: {kind: iso8608, class: C, speed: 16.666666666666668, seed: 2, fade: 30.0}
    moment: {M0: 0.0}
    T: 10.0

# Comfort by ISO 2631-1 at the driver's seat (a_wz: on the random roads the exact
# stationary value; vdv: the run's), handling by the dynamic tyre load, travel by the
# peak deflection; each normalised by the vehicle's own value in each case.
optimize:
  aggregate: weighted_sum
  weights: {a_wz: 0.25, vdv: 0.25, l_rms: 0.25, d_max: 0.25}
  bounds:
    Kf: [15000.0, 80000.0]
    Kr: [15000.0, 80000.0]
    Cf: [500.0, 8000.0]
    Cr: [500.0, 8000.0]
  constraints:
    d_max: {max: 0.10}
    static_defl_f: {max: 0.15}
    static_defl_r: {max: 0.15}
  # IPOPT's barrier parameter from a probing step, not the quality function: measured on
  # this study, the same optimum (J to 1e-10) in 19 iterations instead of 27; on the
  # load cases it took 50 instead of 19, so it is this study's choice, not the default
  ipopt: {mu_oracle: probing}

# Comfort (the standard's) against road holding, over the three cases.
pareto:
  objectives: [a_wz, l_rms]
  method: epsilon
  points: 8
