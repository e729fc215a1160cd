#!/usr/bin/env bash
# Runs a long test through scripts/run.sh and samples each daemon's memory while it runs.
#
#   scripts/soak.sh --out DIR [--every SECONDS] [run.sh's other arguments ...]
#
# Every SECONDS (default 60) the resident set (VmRSS) and its peak (VmHWM) of the three daemons go
# to DIR/rss.csv (elapsed_s, role, rss_kib, hwm_kib); at the end the script prints, per daemon, the
# first and last sample and the largest change after the first minute, then run.sh's summary.
# A memory that grows with the test's length shows as a last sample above the first. Exits with
# run.sh's code.
set -uo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"

out=""
every=60
args=()
while [ $# -gt 0 ]; do
  case "$1" in
    -h|--help) sed -n '2,10p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    --out) [ $# -ge 2 ] || { echo "soak.sh: --out needs a value" >&2; exit 2; }; out="$2"; args+=("$1" "$2"); shift 2 ;;
    --every) [ $# -ge 2 ] || { echo "soak.sh: --every needs a value" >&2; exit 2; }; every="$2"; shift 2 ;;
    *) args+=("$1"); shift ;;
  esac
done
[ -n "$out" ] || { echo "soak.sh: --out DIR is required (rss.csv goes there)" >&2; exit 2; }
case "$every" in ''|*[!0-9]*|0) echo "soak.sh: --every must be a whole number of seconds > 0, not '$every'" >&2; exit 2 ;; esac

"$root/scripts/run.sh" "${args[@]}" &
runner=$!
trap 'kill -TERM $runner 2>/dev/null' INT TERM

# The daemons are run.sh's children; sample them until run.sh ends.
start=$(date +%s)
samples="$(mktemp)"
echo "elapsed_s,role,rss_kib,hwm_kib" >"$samples"
sample() {
  local now pid role rss hwm
  now=$(( $(date +%s) - start ))
  for pid in $(pgrep -P "$runner" 2>/dev/null); do
    role="$(sed -n 's/^Name:\s*rths-//p' "/proc/$pid/status" 2>/dev/null)"
    [ -n "$role" ] || continue
    rss="$(sed -n 's/^VmRSS:\s*\([0-9]*\) kB/\1/p' "/proc/$pid/status" 2>/dev/null)"
    hwm="$(sed -n 's/^VmHWM:\s*\([0-9]*\) kB/\1/p' "/proc/$pid/status" 2>/dev/null)"
    [ -n "$rss" ] && echo "$now,$role,$rss,$hwm" >>"$samples"
  done
}
# The first sample after 5 s (the daemons have loaded and locked their memory), then every interval.
next=5
while kill -0 "$runner" 2>/dev/null; do
  if [ $(( $(date +%s) - start )) -ge "$next" ]; then
    sample
    next=$(( next + every ))
  fi
  sleep 1
done
wait "$runner"
code=$?
mkdir -p "$out" && mv "$samples" "$out/rss.csv"

# The process names are cut to 15 characters by the kernel (rths-numerical-substructure -> rths-numerical-).
awk -F, 'NR > 1 {
    if (!($2 in first)) { first[$2] = $3; t0[$2] = $1; lo[$2] = $3; hi[$2] = $3 }
    last[$2] = $3; t1[$2] = $1
    if ($1 - t0[$2] >= 60) { if ($3 < lo[$2]) lo[$2] = $3; if ($3 > hi[$2]) hi[$2] = $3 }
  }
  END {
    printf "%-16s %10s %10s %12s %8s\n", "daemon", "first MiB", "last MiB", "span MiB", "samples"
    for (r in first) printf "%-16s %10.1f %10.1f %12.2f %5d-%ds\n", r, first[r] / 1024, last[r] / 1024, (hi[r] - lo[r]) / 1024, t0[r], t1[r]
  }' "$out/rss.csv"
exit $code
