"""On board, as in Section VI: a 2D navigator fed from a 3D UWB range and a known relative height.

The quadcopter holds its height; the landmark (a hovering UAV) sends its height, so the planar
distance is d = sqrt(r^2 - dz^2) (rangedock.planar_distance) and the odometry is the horizontal
part of the displacement. Noise is drawn from a seeded Generator (no global random state).

Run: python examples/03_onboard_planar.py
"""

import numpy as np

import rangedock as rd

rng = np.random.default_rng(7)
params = rd.DockingParams(
    period=0.1, max_speed=0.75, estimator_gain=10.0, control_gain=5.0, excitation_gain=4.0,
    terminal_distance=1.5,   # Section VI: stop 1.5 m away so as not to hit the target UAV
)
landmark = np.array([0.0, 0.0, 3.0])
uav = np.array([-14.0, -17.0, 1.5])


def uwb_range() -> float:
    return float(np.linalg.norm(uav - landmark) + rng.normal(0.0, 0.05))


nav = rd.DockingNavigator(params)
u = nav.start(rd.planar_distance(uwb_range(), uav[2] - landmark[2]))
k = 0
while not nav.docked and k < 3000:
    k += 1
    move = np.array([*(params.period * u), 0.0])                       # fly; height held
    uav = uav + move
    flow = rd.planar_displacement(move) + rng.normal(0.0, 0.005, 2)    # optical-flow odometry
    u = nav.step(rd.planar_distance(uwb_range(), uav[2] - landmark[2]), flow)

planar = np.linalg.norm(uav[:2] - landmark[:2])
print(f"{nav.status.name} after {k * params.period:.1f} s; planar distance {planar:.2f} m; "
      f"rejected readings {nav.rejections}")
