#!/usr/bin/env bash
# Runs each libFuzzer target of fuzz/ for a fixed time, one after another, and prints one JSON
# object per target: executions, executions per second, crashes (crash/timeout/leak/oom
# artifacts), corpus size. Each run starts from the committed corpus fuzz/corpus/<target>/
# (copied into a work folder, so the committed one is not changed) with fuzz/dict/<target>.dict
# when present; artifacts stay in the work folder (printed), to be fixed and then committed into
# fuzz/corpus/<target>/ as crash_<what> (tests/fuzz/corpus_replay_test.cc replays them).
#   bench/fuzz_bench.sh [SECONDS (default 60)] [TARGET ...]   (default: carmen g2o relations submap)
# The fuzzers come from a clang build with -DADIT_FUZZ=ON (docs/development.md "Fuzzing"); FUZZ_BUILD names it
# (default build-fuzz), FUZZ_WORK the work folder (default a new temp folder).
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-60}"
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(carmen g2o relations submap)
build="${FUZZ_BUILD:-build-fuzz}"
work="${FUZZ_WORK:-$(mktemp -d /tmp/adit_fuzz.XXXXXX)}"
for target in "${targets[@]}"; do
  exe="$build/bin/fuzz_$target"
  if [ ! -x "$exe" ]; then
    echo "fuzz_bench: $exe not built (cmake --build $build --target adit_fuzzers)" >&2
    exit 2
  fi
  corpus="$work/$target/corpus"
  artifacts="$work/$target/artifacts"
  mkdir -p "$corpus" "$artifacts"
  cp -n fuzz/corpus/"$target"/* "$corpus"/ 2>/dev/null || true
  dict=()
  [ -f "fuzz/dict/$target.dict" ] && dict=(-dict="fuzz/dict/$target.dict")
  log="$work/$target/fuzz.log"
  start=$(date +%s.%N)
  set +e
  runs=()
  [ -n "${FUZZ_RUNS:-}" ] && runs=(-runs="$FUZZ_RUNS")
  nice -n "${FUZZ_NICE:-10}" "$exe" "$corpus" "${dict[@]}" "${runs[@]}" -max_total_time="$seconds" \
    -timeout=10 -rss_limit_mb=2048 \
    -max_len=8192 -print_final_stats=1 -artifact_prefix="$artifacts/" >"$log" 2>&1
  rc=$?
  set -e
  end=$(date +%s.%N)
  stat() { sed -n "s/^stat::$1: *//p" "$log" | tail -1; }
  execs=$(stat number_of_executed_units)
  rate=$(stat average_exec_per_sec)
  rss=$(stat peak_rss_mb)
  crashes=$(find "$artifacts" -type f | wc -l)
  files=$(find "$corpus" -type f | wc -l)
  printf '{"target": "%s", "seconds": %.1f, "executions": %s, "exec_per_s": %s, "crashes": %s, "corpus_files": %s, "peak_rss_mb": %s, "exit_code": %s, "log": "%s", "artifacts": "%s"}\n' \
    "$target" "$(awk -v a="$start" -v b="$end" "BEGIN{print b-a}")" "${execs:-0}" "${rate:-0}" "$crashes" "$files" \
    "${rss:-0}" "$rc" "$log" "$artifacts"
done
