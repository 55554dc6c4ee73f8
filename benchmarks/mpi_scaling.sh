#!/usr/bin/env bash
# Strong scaling of `bstune bench` and `bstune tune` over MPI ranks and threads on this machine
# (docs/performance.md "Over MPI ranks"). Usage: benchmarks/mpi_scaling.sh [BUILD_DIR] [OUT_DIR]
# Runs the shipped bench (the controllers whose gains exist) and 100 evaluations of the
# lane-keeping tuning job as one process with 1 and 2 threads, and under mpirun with 1, 2 and 4
# ranks of one thread (4: oversubscribed on 2 cores); prints seconds, and for tune the seconds
# per evaluation from GAINS.json's time_s. Checks that every configuration writes the same
# metrics.csv and the same gains.
set -euo pipefail
cd "$(dirname "$0")/.."
build="${1:-build}"
out="${2:-/tmp/bstune_mpi_scaling}"
bstune="$build/bstune"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
export OMPI_MCA_btl_vader_single_copy_mechanism=none
rm -rf "$out" && mkdir -p "$out"
configs=("1x1:--threads 1" "1x2:--threads 2" "np1x1:mpirun -np 1 --threads 1"
         "np2x1:mpirun -np 2 --threads 1" "np4x1:mpirun --oversubscribe -np 4 --threads 1")
run() {  # NAME COMMAND...: the command's wall time in seconds
  local start end
  start=$(date +%s.%N)
  "$@" > "$out/$name.log" 2>&1
  end=$(date +%s.%N)
  echo "$end - $start" | bc
}
printf "%-8s %10s %12s %14s\n" config "bench [s]" "tune [s]" "tune [ms/eval]"
for c in "${configs[@]}"; do
  name="${c%%:*}"
  spec="${c#*:}"
  launcher=()
  if [[ "$spec" == mpirun* ]]; then
    read -r -a words <<< "${spec% --threads*}"
    launcher=("${words[@]}")
  fi
  threads="${spec##*--threads }"
  tb=$(run "${launcher[@]}" "$bstune" bench tuning/bench_lane_keeping.json --out "$out/bench_$name" \
       --threads "$threads" --no-plots -q)
  tt=$(run "${launcher[@]}" "$bstune" tune tuning/lane_keeping_tune_white.json --out "$out/tune_$name/g.json" \
       --max-evals 100 --threads "$threads" --no-plots -q)
  per=$(python3 -c "import json;g=json.load(open('$out/tune_$name/g.json'));print('%.1f'%(1e3*g['time_s']/g['evaluations']))")
  printf "%-8s %10.1f %12.1f %14s\n" "$name" "$tb" "$tt" "$per"
done
for c in "${configs[@]:1}"; do
  name="${c%%:*}"
  cmp -s "$out/bench_1x1/metrics.csv" "$out/bench_$name/metrics.csv" || { echo "bench $name differs"; exit 1; }
  python3 - "$out/tune_1x1/g.json" "$out/tune_$name/g.json" <<'PY' || { echo "tune $name differs"; exit 1; }
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:])
sys.exit(0 if (a["gains"], a["cost"]) == (b["gains"], b["cost"]) else 1)
PY
done
echo "every configuration: the same metrics.csv and the same gains and cost"
