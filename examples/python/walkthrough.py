"""bstune from Python, end to end (docs/python.md): a log as a table, the model identified from
it, the controller tuned on a job, the tuned gains simulated, and the run plotted.

    PYTHONPATH=build/python python3 examples/python/walkthrough.py [OUT_DIR]

Run from the repository root. The figure needs matplotlib (python3-matplotlib); without it the
walk-through says so and still runs the rest. CI runs it (tests/python/test_walkthrough.py).
"""

import json
import os
import sys
import warnings

import numpy as np

import bstune

out = sys.argv[1] if len(sys.argv) > 1 else "out/python"
os.makedirs(out, exist_ok=True)

# 1. A log as a table. Here the truth vehicle drives the 80 km/h identification maneuver; a
#    user's own log would come from pandas.read_csv (a DataFrame is taken as it is).
log = bstune.log("tuning/maneuvers/ident_80kph.json")
print("log: %d samples of %s" % (len(log["t"]), ", ".join(list(log)[:6])))
try:
    import pandas

    log = pandas.DataFrame(log)
except ImportError:
    pass  # a dict of numpy arrays is taken the same way

# 2. Identify eq. (83), grey-box, with the car's known mass and geometry.
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    model = bstune.identify(log, vehicle="tuning/vehicles/c_class_sedan.json",
                            input_noise_replicates=0)
print("identified at %.1f km/h: Cf %.4g N/rad, Cr %.4g N/rad, Iz %.4g kg m^2 (%d warnings)"
      % (model.vx * 3.6, model.physical["Cf"], model.physical["Cr"], model.physical["Iz"],
         len(caught)))
model.save(os.path.join(out, "MODEL.json"))

# 3. Tune the paper example's gains (a short budget here; the job's own is 500 evaluations).
budget = int(os.environ.get("BSTUNE_WALKTHROUGH_EVALS", "40"))
last = {}
tuned = bstune.tune("tuning/paper_example_tune.json", max_evals=budget,
                    progress=lambda row: last.update(row))
print("tuned: cost %.4g after %d evaluations of the last source" % (tuned.cost, last["evaluation"]))
with open(os.path.join(out, "GAINS.json"), "w") as f:
    json.dump(tuned.data, f, indent=2)

# 4. Simulate the paper's scenario with the paper's gains and with the tuned ones.
paper = bstune.simulate("tuning/paper_example_noise.json")
mine = bstune.simulate("tuning/paper_example_noise.json", gains=os.path.join(out, "GAINS.json"))
for name, r in (("paper gains", paper), ("tuned gains", mine)):
    print("%-11s e1 rms %.4g, u rms %.4g, noise amplification %.4g"
          % (name, r.metrics["e1_rms"], r.metrics["u_rms"], r.metrics["noise_amplification"]))

# 5. Plot e1 and u of both runs.
try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    print("matplotlib not installed (apt-get install python3-matplotlib): no figure")
else:
    fig, ax = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
    for name, r in (("paper gains", paper), ("tuned gains", mine)):
        ax[0].plot(r.trace["t"], r.trace["e1"], label=name)
        ax[1].plot(r.trace["t"], r.trace["u"], label=name)
    ax[0].set_ylabel("e1")
    ax[1].set_ylabel("u")
    ax[1].set_xlabel("t [s]")
    ax[0].legend()
    fig.savefig(os.path.join(out, "walkthrough.png"), dpi=100)
    print("figure: " + os.path.join(out, "walkthrough.png"))
assert np.isfinite(mine.trace["e1"]).all()
