# Toyota Avalon XLE 2015, 4-DOF model: ONE suspension for how the car is used. A driver
# alone and the car fully laden, over the road hump at three speeds, pulling away. The
# wheel and tyre data are the ASSUMPTIONS of configs/avalon.yaml (the paper gives none).
name: avalon_loadcases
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
  contact: unilateral # the tyre only pushes: the wheel may leave the road
  contact_length: 0.18 # m, tyre footprint 2a, ASSUMED (sedan tyre 0.15-0.2 m): the
                       # tyre sees the road's mean over it, not a point

# Point masses at their seats, x ahead of the curb CG (ASSUMED, typical of a mid-size
# sedan: front hip points 1.35 m behind the front axle, rear bench 2.25 m, the boot's
# load 0.4 m behind the rear axle; 75 kg per occupant, 80 kg of luggage). Fully laden is
# 455 kg, about the Avalon's rated payload.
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

payloads:
  driver:
    - {name: driver, mass: 75.0, x: -0.12}
  laden:
    - {name: driver, mass: 75.0, x: -0.12}
    - {name: front passenger, mass: 75.0, x: -0.12}
    - {name: rear passengers (3), mass: 225.0, x: -1.02}
    - {name: luggage, mass: 80.0, x: -2.07}

road:                     # the hump of the single-event study; each case sets its speed
  kind: circular_hump
  length: 0.9             # m chord
  height: 0.1             # m
  speed: 4.166666666666667
  t_start: 6.0            # s

moment:                   # pulling away, every case
  M0: 133.0               # N m, nose down
  t_on: 3.0               # s

scenario:
  T: 10.0
  dt: auto
  tol: 1.0e-4

# Each case's weight in the weighted-sum aggregate: the driver alone is the usual use.
scenarios:
  - name: driver_10kmh
    payload: driver
    weight: 2.0
    road: {speed: 2.7777777777777777}
  - name: driver_15kmh
    payload: driver
    weight: 2.0
    road: {speed: 4.166666666666667}
  - name: driver_25kmh
    payload: driver
    weight: 1.0
    road: {speed: 6.944444444444445}
  - name: laden_15kmh
    payload: laden
    weight: 1.0
    road: {speed: 4.166666666666667}
    constraints: {d_max: {max: 0.10}}            # the bump stop, at full load
  - name: laden_25kmh
    payload: laden
    weight: 1.0
    road: {speed: 6.944444444444445}
    constraints: {d_max: {max: 0.10}}

optimize:
  aggregate: weighted_sum
  weights: {a_rms: 0.3333333333333333, l_rms: 0.3333333333333333, d_max: 0.3333333333333333}
  bounds:
    Kf: [15000.0, 80000.0]
    Kr: [15000.0, 80000.0]
    Cf: [500.0, 8000.0]
    Cr: [500.0, 8000.0]
  constraints:            # on every case; the bump stop only where stated above
    d_max: null
    static_defl_f: {max: 0.15}
    static_defl_r: {max: 0.15}
