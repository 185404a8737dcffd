#!/usr/bin/env bash
# Runs every libFuzzer harness of a fuzz build (-DHOPPER_BUILD_FUZZERS=ON, clang) for SECONDS
# each over its committed seed corpus (fuzz/corpus/NAME, read only: new inputs go to
# BUILD/fuzz-corpus/NAME), after replaying every committed regression input once
# (fuzz/regressions/NAME: inputs that once crashed a parser). A crash, sanitizer report, leak,
# uncaught exception or a slow input (> 10 s) fails the run; its reproducer is written to
# BUILD/fuzz-artifacts/. Prints one "fuzz NAME: ..." line per harness with libFuzzer's figures.
#   usage: fuzz/run.sh BUILD_DIR [SECONDS=15]
set -euo pipefail
build="$1"; seconds="${2:-15}"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
status=0 passed=0 failed=0
for exe in "$build"/fuzz/fuzz_*; do
  name="${exe##*/fuzz_}"
  work="$build/fuzz-corpus/$name"; artifacts="$build/fuzz-artifacts"
  mkdir -p "$work" "$artifacts"
  log="$build/fuzz-$name.log"
  regressions=("$root/regressions/$name"/*)
  if [ -e "${regressions[0]}" ]; then
    if ! "$exe" -runs=1 -timeout=10 "${regressions[@]}" > "$log.regressions" 2>&1; then
      echo "fuzz $name: a committed regression input fails again (see $log.regressions)"; status=1; failed=$((failed + 1)); continue
    fi
  fi
  if "$exe" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=4096 -print_final_stats=1 \
       -artifact_prefix="$artifacts/$name-" "$work" "$root/corpus/$name" > "$log" 2>&1; then
    runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
    cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | grep -o '[0-9]*' || echo "?")
    passed=$((passed + 1))
    echo "fuzz $name: ok, $runs executions in ${seconds} s, coverage $cov edges, corpus $(ls "$work" | wc -l) new inputs"
  else
    echo "fuzz $name: FAILED (log $log; reproducer in $artifacts/)"; grep -m3 -E 'ERROR|runtime error|terminate|deadly' "$log" || true
    status=1; failed=$((failed + 1))
  fi
done
echo "fuzz: $passed passed, $failed failed"
exit $status
