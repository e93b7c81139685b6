"""blf-pin in a notebook: paper case 2, two changed gains, two runs, DataFrames, figures, warnings.

Run it from the repository's root (`python docs/notebook.py`) or paste the cells into Jupyter,
where the figures and the warnings show under their cells. tests/test_notebook.py runs it.
"""

# %% load the paper's case 2, then change K2 and k_c: each change is validated like a file
import blf_pin

case2 = blf_pin.load_scenario("scenarios/paper_case2.yaml")
stiff = case2.replace({"controller.K2": 40})  # BlfWarning: dt K2 / lambda_min(M0) = 2.14 > 2
rippled = case2.replace({"constraint.k_c.amplitude": 0.02})  # k_q = 0.1 + 0.02 (cos t, sin t)

# %% run both: the stiff one warns again (BlfWarning) when it breaches its bound at t = 0.075 s
runs = {"K2 = 40": blf_pin.run(stiff), "k_c ripple 0.02": blf_pin.run(rippled)}
print(runs)  # {'K2 = 40': <SimResult 'paper_case2': 2 joints, 76/20001 steps ..., breached at t = 0.075 s ...>, ...}

# %% results as data: a time-indexed DataFrame, columns (signal, joint)
frames = {label: r.to_dataframe() for label, r in runs.items()}
print(frames["k_c ripple 0.02"]["e1"].abs().max())  # max |e1| per joint [rad]
print(frames["k_c ripple 0.02"].loc[5.0:, ("tau", "joint1")].describe())  # joint 1's torque after 5 s

# %% figures: {name: Figure}, or one of them by signal; the breached run marks where it stopped
figures = runs["k_c ripple 0.02"].plot()
breach = runs["K2 = 40"].plot("e1")
