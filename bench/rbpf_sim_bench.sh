#!/bin/bash
# The RBPF mapper on the simulator's built-in worlds: for every world and seed, `adit sim run`
# writes a log and its ground truth, `adit rbpf` maps it (30 particles, the given config or the
# defaults), `adit eval ate` scores the per-scan trajectory. Prints one JSON array (each entry
# holds the eval's own JSON and the filter's report). Not part of the test suite.
# Usage: bench/rbpf_sim_bench.sh [--adit PATH] [--seeds N] [--worlds "W ..."] [--config FILE] [--work DIR]
set -euo pipefail
adit=build/bin/adit seeds=3 worlds="" config="" work=$(mktemp -d)
while [ $# -gt 0 ]; do
  case "$1" in
    --adit) adit=$2; shift 2 ;;
    --seeds) seeds=$2; shift 2 ;;
    --worlds) worlds=$2; shift 2 ;;
    --config) config=$2; shift 2 ;;
    --work) work=$2; shift 2 ;;
    *) echo "rbpf_sim_bench.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
[ -x "$adit" ] || { echo "rbpf_sim_bench.sh: $adit: not an executable (build first)" >&2; exit 2; }
if [ -z "$worlds" ]; then
  worlds=$("$adit" sim worlds | grep -o '"name":"[a-z_]*"' | cut -d'"' -f4 | tr '\n' ' ')
fi
mkdir -p "$work"
echo "["
first=1
for w in $worlds; do
  for s in $(seq 1 "$seeds"); do
    log=$work/${w}_$s.clf
    out=$work/${w}_$s
    "$adit" sim run --world "$w" --seed "$s" --out "$log" > /dev/null
    "$adit" rbpf "$log" --out "$out" --no-progress ${config:+--config "$config"} > "$out.report.json"
    ate=$("$adit" eval ate --trajectory "$out/trajectory.txt" --truth "$log.truth")
    [ $first -eq 1 ] || echo ","
    first=0
    echo "{\"world\": \"$w\", \"seed\": $s, \"ate\": $ate, \"report\": $(cat "$out.report.json")}"
    echo "rbpf_sim_bench: $w seed $s done" >&2
  done
done
echo "]"
