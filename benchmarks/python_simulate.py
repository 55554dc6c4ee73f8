"""bstune.simulate against the C++ API on the same run (issue 36's target: at most 1.2x).

    PYTHONPATH=build/python python3 benchmarks/python_simulate.py [build/benchmarks/bstune_benchmarks]

Times the Python call (best of 15, one thread, the trace's arrays included) and runs the Google
Benchmark BM_RunSimulateInMemory (RunSimulate with nothing written: what the module calls) beside
it; prints both and their ratio (docs/python.md).
"""

import json
import os
import subprocess
import sys
import time

import bstune

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
binary = sys.argv[1] if len(sys.argv) > 1 else os.path.join(root, "build", "benchmarks", "bstune_benchmarks")
scenario = os.path.join(root, "tuning", "paper_example.json")
times = []
for _ in range(15):
    t = time.perf_counter()
    r = bstune.simulate(scenario, threads=1)
    assert r.trace["e1"].shape == (20001,)
    times.append(time.perf_counter() - t)
p = subprocess.run([binary, "--benchmark_filter=BM_RunSimulateInMemory", "--benchmark_format=json",
                    "--benchmark_repetitions=5"], capture_output=True, text=True, check=True)
runs = [b for b in json.loads(p.stdout)["benchmarks"] if b.get("run_type") == "iteration"]
cpp_ms = min(b["real_time"] for b in runs)  # kMillisecond
py_ms = min(times) * 1e3
print("bstune.simulate %.2f ms, RunSimulate %.2f ms: %.3fx" % (py_ms, cpp_ms, py_ms / cpp_ms))
