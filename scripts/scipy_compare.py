#!/usr/bin/env python3
"""bstune against SciPy's solve_ivp on the paper's Section 5.1, at equal accuracy.

The closed loop of tuning/paper_example.json in continuous time (bstune's timing.mode
"continuous"): plant (81), d1 = sin(pi t), d2 = 2 + cos(5 x1), the reference
(1 - e^{-2t}) sin(0.2 t), the DOB (7)-(8), the controller (45) with the model's s2d_dot and
the super-twisting input: 4 plant and 4 controller states, 20 s. It is written here from the
paper, not from bstune's code, and checked against bstune's finest run first (the two must
agree, or the comparison is of different systems).

Accuracy is the largest |e1 - e1_ref| over the 1 kHz grid, against bstune's run at RK4 steps of
1e-5 s. SciPy's solve_ivp (RK45, rtol = atol = 1e-6, the tolerance the issue names) is timed
around the call; bstune's own figure is the run's time it prints ("in N ms"), without the
process's start or the trace's writing (the trace is written as HDF5 after the run when h5py is
there, so that the CSV writer, which works alongside the run, does not share its core). bstune is
then run at the coarsest step or tolerance whose error is at most SciPy's: with its fixed-step
RK4, its Dormand-Prince pair (timing.integrator "dopri5", the method of SciPy's RK45) and its
Radau IIA method ("radau5", the method of SciPy's Radau). SciPy's own stiff solvers (Radau,
LSODA) are timed the same way, at their coarsest tolerance with SciPy's RK45's accuracy, and the
ratios of the times are reported against both. bstune runs on one thread (--threads 1), as SciPy
does; an adaptive run is timed again on all cores, where it records its samples on a second
thread beside the integration (the same results; with trace.h5 on 2 cores, with the CSV trace on
3, since the CSV writer takes one).

Needs Debian's python3-scipy (apt-get install python3-scipy; not a bstune dependency) and a
built bstune; python3-h5py is used when it is there. Usage:
python3 scripts/scipy_compare.py [--bstune build/bstune] [--repeat 3]
"""
import argparse
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.integrate import solve_ivp

try:
    import h5py
except ImportError:  # the CSV trace instead
    h5py = None

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIO = os.path.join(ROOT, "tuning", "paper_example.json")

# The paper's gains (Section 5.1) and plant constants.
A3, A4 = 20.0, 4.0
SIGMA0, SIGMA1, K_S1, K_Z1, K_Z2, EPS1, EPS2 = 100.0, 20.0, 1000.0, 20.0, 10.0, 0.1, 0.05
REF_A, REF_OMEGA = 2.0, 0.2
DURATION = 20.0


def reference(t):
    """y_d and its first three derivatives: y_d = sin(wt) - e^{-at} sin(wt), as Im of exponentials."""
    lam = complex(-REF_A, REF_OMEGA)
    jw = complex(0.0, REF_OMEGA)
    e_jw = complex(math.cos(REF_OMEGA * t), math.sin(REF_OMEGA * t))
    e_lam = math.exp(-REF_A * t) * e_jw
    return [(jw**k * e_jw - lam**k * e_lam).imag for k in range(4)]


def sgn(v):
    return 1.0 if v > 0.0 else -1.0 if v < 0.0 else 0.0


def closed_loop(t, s):
    x1, x2, x3, x4, e0, xi1, xi2, phi2 = (float(v) for v in s)
    y0, y1, y2, y3 = reference(t)
    f_r = 3.0 * x1 * x2 + math.sin(x2)
    s2 = A3 * x3 + A4 * x4  # eq. (18)
    f_n = x1 * x1 + 2.0 * x2 + 3.0 * math.sin(2.0 * x3) + x4
    g = 1.0 + 0.5 * math.cos(0.1 * x1)
    d1 = math.sin(math.pi * t)
    d2 = 2.0 + math.cos(5.0 * x1)
    d1_hat = xi1 + x2 / EPS1  # eq. (7)
    d2_hat = xi2 + x4 / EPS2
    e1, e2 = x1 - y0, x2 - y1
    s1 = e2 + SIGMA0 * e0 + SIGMA1 * e1  # eq. (16)
    s2d = -f_r + y2 - d1_hat - (SIGMA0 * e1 + SIGMA1 * e2) - K_S1 * s1
    z2 = s2 - s2d
    # s2d_dot along the model with d1_hat held (ERRATA: the source "model").
    x2_dot = f_r + s2 + d1_hat
    e2_dot = x2_dot - y2
    f_r_dot = 3.0 * x2 * x2 + (3.0 * x1 + math.cos(x2)) * x2_dot
    s1_dot = e2_dot + SIGMA0 * e1 + SIGMA1 * e2
    s2d_dot = -f_r_dot + y3 - (SIGMA0 * e2 + SIGMA1 * e2_dot) - K_S1 * s1_dot
    phi1 = K_Z1 * math.sqrt(abs(z2)) * sgn(z2)
    u = -(A3 * x4 - s2d_dot + phi1 - phi2) / (A4 * g) - (f_n + d2_hat) / g  # eq. (45)
    return [
        x2,
        f_r + s2 + d1,
        x4,
        f_n + g * u + d2,
        e1,
        -(xi1 + x2 / EPS1) / EPS1 - (f_r + s2) / EPS1,  # eq. (8)
        -(xi2 + x4 / EPS2) / EPS2 - (f_n + g * u) / EPS2,
        -K_Z2 * sgn(z2),
    ]


def run_bstune(bstune, work, substeps=1, tol=None, integrator="dopri5", threads=0):
    """bstune's continuous run at RK4 steps of 1 ms / substeps, or with one of its adaptive
    integrators (dopri5, radau5) at rtol = atol = tol, on `threads` (0: all cores; an adaptive
    run then records beside its integration): (run time [s], t, e1, right-hand sides)."""
    with open(SCENARIO) as f:
        scenario = json.load(f)
    scenario["timing"]["mode"] = "continuous"
    scenario["timing"]["plant_substeps"] = substeps
    if tol is not None:
        scenario["timing"].update({"integrator": integrator, "rtol": tol, "atol": tol})
    name = f"continuous_{substeps}" if tol is None else f"{integrator}_{tol:g}"
    path = os.path.join(work, name + ".json")
    with open(path, "w") as f:
        json.dump(scenario, f)
    out = os.path.join(work, "run_" + name)
    printed = subprocess.run(
        [bstune, "simulate", path, "--out", out, "--no-plots", "--no-limit", "--trace",
         "hdf5" if h5py else "csv", "--threads", str(threads)],
        check=True, capture_output=True, text=True).stdout
    ms = float(re.search(r" in ([0-9.]+) ms", printed).group(1))
    if h5py:
        with h5py.File(os.path.join(out, "trace.h5")) as f:
            t, e1 = f["t"][:], f["e1"][:]
    else:
        data = np.genfromtxt(os.path.join(out, "trace.csv"), delimiter=",", names=True)
        t, e1 = data["t"], data["e1"]
    with open(os.path.join(out, "summary.json")) as f:
        evaluations = json.load(f)["rhs_evaluations"]
    return ms * 1e-3, t, e1, evaluations


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--bstune", default=os.path.join(ROOT, "build", "bstune"))
    parser.add_argument("--repeat", type=int, default=3, help="timed repetitions (the best)")
    args = parser.parse_args()
    grid = np.arange(20001) * 1e-3

    with tempfile.TemporaryDirectory() as work:
        _, t_ref, e1_ref, _ = run_bstune(args.bstune, work, substeps=100)  # RK4 at 1e-5 s
        assert np.allclose(t_ref, grid)

        # The port against bstune: a tight SciPy solution.
        s0 = [0.0] * 8
        tight = solve_ivp(closed_loop, (0.0, DURATION), s0, method="DOP853", rtol=1e-10,
                          atol=1e-10, t_eval=grid)
        e1_tight = tight.y[0] - np.array([reference(t)[0] for t in grid])
        port = np.max(np.abs(e1_tight - e1_ref))
        print(f"the Python port against bstune (DOP853 at 1e-10 / RK4 at 1e-5 s): "
              f"max |e1 difference| {port:.3g} m (max |e1| {np.max(np.abs(e1_ref)):.4g} m)")
        if not port < 1e-7:
            sys.exit("the port and bstune disagree: not the same closed loop")

        def scipy_run(method, tol):
            """SciPy's solve_ivp: (best time [s], right-hand sides, max |e1 error|)."""
            best = math.inf
            for _ in range(args.repeat):
                start = time.perf_counter()
                sol = solve_ivp(closed_loop, (0.0, DURATION), s0, method=method, rtol=tol,
                                atol=tol, t_eval=grid)
                best = min(best, time.perf_counter() - start)
            e1 = sol.y[0] - np.array([reference(t)[0] for t in grid])
            return best, sol.nfev, np.max(np.abs(e1 - e1_ref))

        best, nfev, scipy_error = scipy_run("RK45", 1e-6)
        print(f"SciPy solve_ivp RK45, rtol = atol = 1e-6: {best * 1e3:.0f} ms, "
              f"{nfev} right-hand sides, max |e1 error| {scipy_error:.3g} m")
        # What bstune's run gives beyond the states: the controller's outputs at every sample
        # (u, s2d, the estimates), one evaluation of the loop at each. In Python, after the call:
        sol = solve_ivp(closed_loop, (0.0, DURATION), s0, method="RK45", rtol=1e-6, atol=1e-6,
                        t_eval=grid)
        outputs = math.inf
        for _ in range(args.repeat):
            start = time.perf_counter()
            for k, t in enumerate(grid):
                closed_loop(t, sol.y[:, k])
            outputs = min(outputs, time.perf_counter() - start)
        print(f"  and the loop at its {len(grid)} samples, as bstune's record evaluates it: "
              f"{outputs * 1e3:.0f} ms more")
        # SciPy's stiff solvers at RK45's accuracy: the fastest is SciPy at its best here.
        scipy_best = best
        for method in ("Radau", "LSODA"):
            for tol in (1e-5, 6e-6, 3e-6, 2e-6, 1e-6, 3e-7, 1e-7, 3e-8):
                seconds, nfev, error = scipy_run(method, tol)
                if error <= scipy_error:
                    print(f"SciPy solve_ivp {method} at equal accuracy, rtol = atol = {tol:g}: "
                          f"{seconds * 1e3:.0f} ms, {nfev} right-hand sides (Jacobians' "
                          f"included), max |e1 error| {error:.3g} m")
                    scipy_best = min(scipy_best, seconds)
                    break

        def at_equal_accuracy(label, runs, adaptive=False):
            """The first of `runs` (description, arguments) whose error is at most SciPy's; an
            adaptive one on one thread and with its record beside (the same results)."""
            for description, run_args in runs:
                one, beside, error, evaluations = [], [], None, 0
                for _ in range(args.repeat):
                    seconds, _, e1, evaluations = run_bstune(args.bstune, work, **run_args,
                                                             threads=1)
                    one.append(seconds)
                    error = np.max(np.abs(e1 - e1_ref))
                    if adaptive:
                        beside.append(run_bstune(args.bstune, work, **run_args)[0])
                times = min(one)
                also = ""
                if adaptive:
                    also = f" ({min(beside) * 1e3:.2f} ms with the record beside)"
                print(f"bstune continuous, {description}: {times * 1e3:.2f} ms{also}, "
                      f"{evaluations} right-hand sides, max |e1 error| {error:.3g} m")
                if error <= scipy_error:
                    print(f"  {label} at equal accuracy ({error:.3g} <= {scipy_error:.3g} m), on "
                          f"one thread: bstune {times * 1e3:.2f} ms: {best / times:.0f}x SciPy's "
                          f"RK45 ({(best + outputs) / times:.0f}x with the outputs), "
                          f"{scipy_best / times:.0f}x SciPy's fastest")
                    if adaptive:
                        times = min(beside)
                        print(f"  and with the record on a second core: bstune "
                              f"{times * 1e3:.2f} ms: {best / times:.0f}x SciPy's RK45 "
                              f"({(best + outputs) / times:.0f}x with the outputs), "
                              f"{scipy_best / times:.0f}x SciPy's fastest")
                    return
            print(f"  {label}: no run reached SciPy's accuracy")

        at_equal_accuracy("fixed-step RK4", [(f"RK4 at {1e-3 / k:.2g} s", {"substeps": k})
                                             for k in (1, 2, 5, 10, 20, 50)])
        at_equal_accuracy("Dormand-Prince", [(f"dopri5 at rtol = atol = {tol:g}", {"tol": tol})
                                             for tol in (1e-6, 3e-7, 1e-7, 3e-8, 1e-8)],
                          adaptive=True)
        at_equal_accuracy("Radau IIA", [(f"radau5 at rtol = atol = {tol:g}",
                                         {"tol": tol, "integrator": "radau5"})
                                        for tol in (1e-5, 6e-6, 3e-6, 2e-6, 1e-6, 3e-7, 1e-7)],
                          adaptive=True)

if __name__ == "__main__":
    main()
