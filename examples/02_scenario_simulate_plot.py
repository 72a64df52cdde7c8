"""Load a shipped scenario, change one gain, simulate, read the metrics, save the paper's plots.

Run: python examples/02_scenario_simulate_plot.py   (needs pip install 'rangedock[plot]')
"""

import rangedock as rd
from rangedock import plotting

print("shipped scenarios:", ", ".join(rd.list_scenarios()))

scenario = rd.load_scenario("fig2d")                    # or a path to your own TOML file
weaker = scenario.replace(params={"excitation_gain": 1.0}, name="fig2d, C = 1")   # = Fig. 2c

for sc in (scenario, weaker):
    traj = rd.simulate(sc)
    m = traj.metrics()
    print(f"{sc.name:14s} docked in {m.docking_time:5.1f} s, localized in {m.localization_time:5.1f} s, "
          f"path {m.path_length:5.1f} m")

traj = rd.simulate(scenario)
plotting.plot_states(traj).savefig("fig2d_states.png")     # Fig. 2: q red, q_hat blue, q_tilde green
plotting.plot_path(traj).savefig("fig2d_path.png")         # Fig. 3 style
plotting.plot_lyapunov(traj).savefig("fig2d_lyapunov.png") # V_k and Delta V_k of (12)
traj.to_csv("fig2d.csv")                                   # columns named with units
print("wrote fig2d_states.png, fig2d_path.png, fig2d_lyapunov.png, fig2d.csv")
