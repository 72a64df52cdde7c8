"""Algorithm 1 by hand: a DockingNavigator flown over the integrator plant (2).

The navigator never sees where the landmark is. Each period it gets the distance d_k and the
displacement phi_{k-1} of the last move, and returns the next velocity command (||u|| <= U).

Run: python examples/01_navigator_by_hand.py
"""

import numpy as np

import rangedock as rd

params = rd.DockingParams(
    period=0.1,            # T [s]
    max_speed=0.75,        # U [m/s]
    estimator_gain=10.0,   # Gamma = alpha I (paper: alpha)
    control_gain=5.0,      # beta
    excitation_gain=4.0,   # C
    excitation=rd.excitation.planar(n_steps=36),   # Remark III.2
    terminal_distance=0.5,                         # d_eps: hover once closer than this [m]
)

landmark = np.array([12.0, -7.0])   # unknown to the navigator
uav = np.array([-13.0, -39.0])      # p_0

nav = rd.DockingNavigator(params)
u = nav.start(np.linalg.norm(uav - landmark))
for k in range(1, 3001):
    move = params.period * u                  # the plant (2): p_{k+1} = p_k + T u_bar_k
    uav = uav + move
    distance = np.linalg.norm(uav - landmark)
    if k == 100:
        distance = float("nan")               # a dropout: rejected, counted, never raised
    u = nav.step(distance, move)              # (d_k, phi_{k-1}) -> u_bar_k
    if k % 200 == 0 or nav.docked:
        error = np.linalg.norm(nav.estimate - (uav - landmark))
        print(f"t = {k * params.period:5.1f} s  d = {distance:6.2f} m  |q_tilde| = {error:6.3f} m  {nav.status.name}")
    if nav.docked:
        break

print(f"estimated landmark position: {uav - nav.estimate} (true {landmark})")
print(f"rejected readings: {nav.rejections}")
