#!/usr/bin/env bash
# The long fuzzing campaign: every libFuzzer target of the parsers (fuzz/targets.cc) for RUNS
# executions (default 10^6) under AddressSanitizer and UndefinedBehaviorSanitizer, from its seed
# corpus, two targets at a time. A count of executions, not a time, so a campaign is the same
# work on any machine.
#
#   bash scripts/fuzz.sh [RUNS] [TARGET...]
#   bash scripts/fuzz.sh report [TARGET...]   # only the table, from the last campaign's logs
#
# Builds build-sanitize/ as scripts/test.sh does. The corpus grows in build-sanitize/fuzz/
# campaign/NAME (kept between campaigns), crashes go to build-sanitize/fuzz/artifacts/, and the
# figures (executions, speed, coverage, corpus, peak memory, findings) to
# build-sanitize/fuzz/campaign.md — docs/fuzzing.md holds the last campaign's. Exits 1 if any
# target found anything; each finding becomes a regression seed in fuzz/corpus/NAME and a test.
# Env: JOBS (targets in parallel, default 2), MAX_LEN (default 8192), BUILD (build-sanitize).
set -euo pipefail
cd "$(dirname "$0")/.."
runs="${1:-1000000}"
shift || true
report_only=0
if [[ "$runs" == report ]]; then report_only=1; fi
jobs="${JOBS:-2}"
max_len="${MAX_LEN:-8192}"
build="${BUILD:-build-sanitize}"
generator=()
if [[ ! -f "$build/CMakeCache.txt" ]] && command -v ninja >/dev/null; then generator=(-GNinja); fi
CXX=clang++ cmake -S . -B "$build" "${generator[@]}" \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O2 -g1 -DNDEBUG" \
  -DBSTUNE_SANITIZE=ON -DBSTUNE_FUZZ=ON -DBSTUNE_BUILD_BENCHMARKS=OFF >/dev/null
targets=("$@")
if ((${#targets[@]} == 0)); then
  # Every target the build knows (fuzz/CMakeLists.txt), by its smoke test's name.
  targets=($(ctest --test-dir "$build" -N -L fuzz | sed -n 's/.*Test *#[0-9]*: Fuzz\.//p'))
fi
out="$build/fuzz"
mkdir -p "$out/artifacts"
if ((!report_only)); then
cmake --build "$build" -j "$(nproc)" --target $(printf 'fuzz_%s ' "${targets[@]}")

run_one() {
  local name=$1 dir="$out/campaign/$1" log="$out/campaign/$1.log"
  mkdir -p "$dir"
  local corpora=("$dir" "$out/seeds/$name")
  [[ -d "fuzz/corpus/$name" ]] && corpora+=("fuzz/corpus/$name")
  local start=$SECONDS rc=0
  ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    "$out/fuzz_$name" -runs="$runs" -seed=1 -timeout=20 -rss_limit_mb=2560 \
    -max_len="$max_len" -print_final_stats=1 -artifact_prefix="$out/artifacts/$name-" \
    "${corpora[@]}" >"$log" 2>&1 || rc=$?
  echo "$name $rc $((SECONDS - start))" >"$out/campaign/$name.result"
  echo "fuzz.sh: $name done (exit $rc, $((SECONDS - start)) s)" >&2
}
export -f run_one
export out runs max_len
printf '%s\n' "${targets[@]}" | xargs -P "$jobs" -I{} bash -c 'run_one {}'
fi

# The figures, one row per target.
report="$out/campaign.md"
{
  echo "| target | executions | exec/s | wall [s] | coverage (edges) | features | corpus | peak RSS [MB] | findings |"
  echo "|---|---|---|---|---|---|---|---|---|"
} >"$report"
failed=0
for name in "${targets[@]}"; do
  read -r _ rc wall <"$out/campaign/$name.result"
  log="$out/campaign/$name.log"
  stat() { sed -n "s/^stat::$1: *//p" "$log" | tail -1; }
  last=$(grep -E '^#[0-9]+' "$log" | tail -1 || true)
  cov=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<<"$last")
  ft=$(sed -n 's/.* ft: \([0-9]*\).*/\1/p' <<<"$last")
  corp=$(sed -n 's/.* corp: \([^ ]*\).*/\1/p' <<<"$last")
  findings=$(find "$out/artifacts" -name "$name-*" | wc -l)
  executions=$(stat number_of_executed_units)
  if ((rc != 0 || findings != 0)); then failed=1; fi
  echo "| $name | ${executions:-0} | $(( ${executions:-0} / (wall > 0 ? wall : 1) )) | $wall | $cov | $ft | $corp | $(stat peak_rss_mb) | $findings |" >>"$report"
done
cat "$report"
if ((failed)); then
  echo "fuzz.sh: findings in $out/artifacts (logs in $out/campaign/*.log)" >&2
  exit 1
fi
