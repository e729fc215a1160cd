#!/usr/bin/env bash
# Runs one real-time hybrid test through the three daemons.
#
#   scripts/run.sh [CONFIG] [--compensator none|iff|ambc] [--force-tracking] [--rig virtual|ideal|udp]
#                  [--pacing realtime|free] [--overrun wait|hold|abort] [--duration SECONDS]
#                  [--record FILE] [--scale X] [--no-noise] [--seed N] [--format csv|parquet]
#                  [--out DIR] [--replace] [--ipc-prefix NAME] [--cpu N|none] [--allow-unstable]
#
# Builds in release if needed, predicts the hybrid loop's stability (an unstable one is refused,
# exit 2, unless --allow-unstable), removes what a crashed earlier run left in iceoryx2, starts
# controller, numerical-substructure and plant-sim (the clock last), waits, stops all three on
# Ctrl-C, prints the summary, and exits non-zero if any daemon failed. Results go to
# runs/<UTC timestamp>-<config name>/ unless --out says otherwise; a directory holding an earlier
# run is refused (exit 2) unless --replace, which removes that run's files first. --cpu pins the
# daemons to CPU N instead of the config's `[realtime] cpu` (none: no pinning); a CPU that a running
# test holds is refused (exit 2), as a prefix in use is. CONFIG is
# configs/lab.toml unless given: the paper's test as a real rig can run it (configs/paper.toml is
# the paper's exact case, whose commands no real converter could follow).
set -uo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"

usage() { sed -n '2,15p' "$0" | sed 's/^# \{0,1\}//'; }

config=configs/lab.toml
out=""
prefix="rths_"
replace=()
allow=()
overrides=()
while [ $# -gt 0 ]; do
  case "$1" in
    -h|--help) usage; exit 0 ;;
    --compensator|--rig|--pacing|--overrun|--duration|--seed|--record|--scale|--format|--cpu)
      [ $# -ge 2 ] || { echo "run.sh: $1 needs a value" >&2; exit 2; }
      overrides+=("$1" "$2"); shift 2 ;;
    --force-tracking|--no-noise) overrides+=("$1"); shift ;;
    --replace) replace=(--replace); shift ;;
    --allow-unstable) allow=(--allow-unstable); shift ;;
    --out) [ $# -ge 2 ] || { echo "run.sh: --out needs a value" >&2; exit 2; }; out="$2"; shift 2 ;;
    --ipc-prefix) [ $# -ge 2 ] || { echo "run.sh: --ipc-prefix needs a value" >&2; exit 2; }; prefix="$2"; shift 2 ;;
    -*) echo "run.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
    *) config="$1"; shift ;;
  esac
done
[ -f "$config" ] || { echo "run.sh: config $config not found" >&2; exit 2; }
name="$(basename "$config" .toml)"
[ -n "$out" ] || out="runs/$(date -u +%Y%m%dT%H%M%SZ)-$name"

# Checked once, up front, before the daemons' logs are opened there: an earlier run's files are
# refused, or removed with --replace, so that nothing old is left beside the new results. A test ran
# there only if it left samples or a summary: what a start refused before the first tick left (the
# daemons' logs and reports, the prediction, the config as given) is no earlier run, and goes.
if [ -d "$out" ]; then
  ran=0
  for f in summary.json samples.csv samples.parquet; do
    [ -f "$out/$f" ] && [ ! -L "$out/$f" ] && ran=1
  done
  if [ $ran -eq 0 ]; then
    for f in controller numerical-substructure plant-sim; do
      for g in "$out/$f.log" "$out/$f.json"; do
        [ -f "$g" ] && [ ! -L "$g" ] && { rm -f "$g" || exit 1; }
      done
    done
    for g in "$out/prediction.json" "$out/config.toml"; do
      [ -f "$g" ] && [ ! -L "$g" ] && { rm -f "$g" || exit 1; }
    done
  fi
  earlier=()
  for f in summary.json samples.csv samples.parquet config.toml "$out"/*.json "$out"/*.log; do
    f="$(basename "$f")"
    [ -f "$out/$f" ] && [ ! -L "$out/$f" ] && earlier+=("$f")
  done
  if [ "${#earlier[@]}" -gt 0 ]; then
    if [ "${#replace[@]}" -eq 0 ]; then
      echo "run.sh: $out holds ${earlier[0]} from an earlier run; pass --replace to overwrite" >&2
      exit 2
    fi
    for f in "${earlier[@]}"; do rm -f "$out/$f" || exit 1; done
  fi
fi

# RTHS_BIN_DIR runs binaries built elsewhere (the tests use the debug build); else build release.
if [ -n "${RTHS_BIN_DIR:-}" ]; then
  bin="$RTHS_BIN_DIR"
else
  cargo build --release --locked --quiet --bins || { echo "run.sh: build failed" >&2; exit 1; }
  bin="$root/target/release"
fi
# One test per iceoryx2 prefix: a second one would mix its messages into the running ring. The lock
# (fd 9, inherited by the daemons) is held until the last of them ends; the kernel drops it even
# after kill -9, so it is never stale. Its directory is this user's alone.
lockdir="${XDG_RUNTIME_DIR:+$XDG_RUNTIME_DIR/rths}"
[ -n "$lockdir" ] || lockdir="/tmp/rths-$(id -u)"
mkdir -p -m 0700 "$lockdir" || exit 1
if [ ! -O "$lockdir" ] || [ -n "$(find "$lockdir" -maxdepth 0 -perm /022)" ]; then
  echo "run.sh: $lockdir (the prefix locks) is not this user's alone: remove it, or set XDG_RUNTIME_DIR" >&2
  exit 2
fi
lockfile="$lockdir/$prefix.lock"
exec 9<>"$lockfile" || exit 1
if ! flock -n 9; then
  holder="$(sed -n 's/^out=//p' "$lockfile")"
  holder_pid="$(sed -n 's/^pid=//p' "$lockfile")"
  echo "run.sh: the iceoryx2 prefix $prefix is in use by the test in ${holder:-an unknown run directory} (run.sh pid ${holder_pid:-unknown}): wait for it to end, or choose another --ipc-prefix" >&2
  exit 2
fi
# The run directory as an absolute path: `rths monitor` and `rths scope` find the last run by it.
case "$out" in /*) out_abs="$out" ;; *) out_abs="$PWD/$out" ;; esac
printf 'pid=%s\nout=%s\n' "$$" "$out_abs" >"$lockfile"

# One test per pinned CPU too: two tests pinned to one CPU share it at real-time priority and both
# run late, silently. The CPU's lock (fd 8, inherited by the daemons like the prefix's) is held by
# the test whose daemons are pinned there (the config's `[realtime] cpu`, or --cpu); a test that pins
# nothing holds no CPU.
cpu="$("$bin/rths" pinned-cpu --config "$config" "${overrides[@]}")" || exit $?
if [ -n "$cpu" ]; then
  cpulock="$lockdir/cpu$cpu.lock"
  exec 8<>"$cpulock" || exit 1
  if ! flock -n 8; then
    holder="$(sed -n 's/^out=//p' "$cpulock")"
    holder_pid="$(sed -n 's/^pid=//p' "$cpulock")"
    holder_prefix="$(sed -n 's/^prefix=//p' "$cpulock")"
    free=()
    for ((c = 0; c < $(nproc --all); c++)); do
      [ "$c" = "$cpu" ] && continue
      flock -n "$lockdir/cpu$c.lock" true 2>/dev/null && free+=("$c")
    done
    if [ "${#free[@]}" -gt 0 ]; then
      how="pin this one to a free CPU with --cpu ${free[0]} (free: ${free[*]})"
    else
      how="run it unpinned beside it with --cpu none (no other CPU is free)"
    fi
    echo "run.sh: CPU $cpu is held by the test in ${holder:-an unknown run directory} (ipc prefix ${holder_prefix:-unknown}, run.sh pid ${holder_pid:-unknown}), pinned there: a second test on it would make both late. Wait for it to end, or $how" >&2
    exit 2
  fi
  printf 'pid=%s\nout=%s\nprefix=%s\n' "$$" "$out_abs" "$prefix" >"$cpulock"
fi

mkdir -p "$out" || exit 1
"$bin/rths" clean --ipc-prefix "$prefix" || exit $?   # 2: the prefix's shared memory is not usable

# The hybrid loop's stability, predicted from the model before the rig is armed (docs/model.md §9):
# an unstable loop is refused here (exit 2, naming the mode and the margins) unless --allow-unstable.
"$bin/rths" predict --config "$config" "${overrides[@]}" --out "$out" "${allow[@]}" || exit $?

export RTHS_GIT_COMMIT="$(git rev-parse --short HEAD 2>/dev/null || echo unknown)"
# The daemons stop (SIGTERM from the kernel, the normal ramp-out) if this script dies, even by kill -9.
export RTHS_SUPERVISOR_PID=$$
args=(--config "$config" "${overrides[@]}" "${replace[@]}" --out "$out" --ipc-prefix "$prefix")
roles=(controller numerical-substructure plant-sim)
pids=()
for role in "${roles[@]}"; do
  # What a daemon prints goes to its log too: run.sh prints the summary once, at the end.
  "$bin/rths-$role" "${args[@]}" >"$out/$role.log" 2>&1 &
  pids+=($!)
done

stopping=0
stop_all() {
  stopping=1
  kill -TERM "${pids[@]}" 2>/dev/null
}
trap stop_all INT TERM

first_failed=""
first_code=0
declare -A ended=() codes=() alive_at_failure=()
# Which daemons are still alive (running, not a zombie waiting to be reaped) when the first fails.
note_alive() {
  local i pid state
  for i in "${!pids[@]}"; do
    pid=${pids[$i]}
    [ -z "${ended[$pid]:-}" ] || continue
    state="$(sed -n 's/^State:[[:space:]]*\([A-Z]\).*/\1/p' "/proc/$pid/status" 2>/dev/null)"
    [ -n "$state" ] && [ "$state" != Z ] && [ "$state" != X ] && alive_at_failure[${roles[$i]}]=1
  done
}
order=()
# One daemon has ended with `code`: the first to fail decides run.sh's exit code and stops the others.
ended_with() {
  local pid=$1 code=$2 i
  [ -z "${ended[$pid]:-}" ] || return 0
  ended[$pid]=$code
  for i in "${!pids[@]}"; do
    [ "${pids[$i]}" = "$pid" ] || continue
    codes[${roles[$i]}]=$code
    order+=("${roles[$i]}")
    # After a stop signal, 130 (stopped before the test started) is a clean exit too.
    if [ "$code" -ne 0 ] && [ -z "$first_failed" ] && ! { [ $stopping -eq 1 ] && [ "$code" -eq 130 ]; }; then
      first_failed=${roles[$i]}; first_code=$code
      note_alive
      stop_all   # the others stop now instead of at their input timeouts
    fi
  done
}
while [ "${#ended[@]}" -lt "${#pids[@]}" ]; do
  done_pid=""
  wait -n -p done_pid
  code=$?
  if [ -n "${done_pid:-}" ]; then
    ended_with "$done_pid" "$code"
  else
    # No pid: a trapped signal interrupted the wait (wait again), or bash has already reaped some
    # daemons (those that fail together at start-up can end inside a trap; wait -n then answers 127,
    # or another code, with no pid). `wait PID` still knows the status of each one that is gone, so
    # the loop always ends.
    for pid in "${pids[@]}"; do
      [ -n "${ended[$pid]:-}" ] && continue
      kill -0 "$pid" 2>/dev/null && continue
      wait "$pid"
      ended_with "$pid" "$?"
    done
  fi
done

# Name the daemon that failed, not the first to exit (a stopped peer often exits before the one that
# failed has ramped out): one that failed on its own (its log names no culprit), else the one the
# others name ("<role>: culprit: <peer>" in their logs), plant-sim's word first on a tie (the clock
# sees both the targets and the commands).
if [ -n "$first_failed" ]; then
  culprit=""
  declare -A votes=()
  for role in "${order[@]}"; do
    code=${codes[$role]}
    [ "$code" -ne 0 ] || continue
    [ $stopping -eq 1 ] && [ "$code" -eq 130 ] && continue
    named="$(sed -n "s/^$role: culprit: //p" "$out/$role.log" | tail -n 1)"
    if [ -z "$named" ]; then
      [ -n "$culprit" ] || culprit=$role
    elif [ "$named" != unknown ]; then
      weight=2
      [ "$role" = plant-sim ] && weight=3
      votes[$named]=$((${votes[$named]:-0} + weight))
    fi
  done
  if [ -z "$culprit" ]; then
    best=0
    for role in "${roles[@]}"; do
      if [ "${votes[$role]:-0}" -gt "$best" ]; then best=${votes[$role]}; culprit=$role; fi
    done
  fi
  if [ -n "$culprit" ] && [ "${codes[$culprit]:-0}" -ne 0 ]; then
    first_failed=$culprit; first_code=${codes[$culprit]}
  elif [ -n "$culprit" ]; then
    first_failed=$culprit
  fi
fi

# The peers the clock never saw on the ring at start-up. One that run.sh itself stopped while it was
# still preparing ends by the stop signal (130, or 143 for a process without a handler): the test
# failed as the clock said, a peer that never came (its code, 4), not by a stop.
never_came=()
for role in "${roles[@]}"; do
  grep -qs "$role is not running" "$out/plant-sim.log" && never_came+=("$role")
done
for role in "${never_came[@]}"; do
  if [ "$role" = "$first_failed" ] && { [ "$first_code" -eq 130 ] || [ "$first_code" -eq 143 ]; }; then
    first_code=${codes[plant-sim]:-4}
  fi
done

# A controller that died wrote no summary: rebuild one from the samples kept, marked incomplete.
if [ ! -f "$out/summary.json" ] && { [ -f "$out/samples.csv" ] || [ -f "$out/samples.parquet" ]; } \
   && [ -n "$first_failed" ]; then
  # The config as run (with the command line's overrides) when the controller got to write it.
  as_run=(--config "$config"); [ -f "$out/config.toml" ] && as_run=()
  # What only this script saw: who failed first, its code, how the controller itself ended.
  "$bin/rths" recover "$out" "${as_run[@]}" --reason "$first_failed failed first (exit $first_code)" \
    --culprit "$first_failed" --exit-code "$first_code" \
    ${codes[controller]:+--controller-exit "${codes[controller]}"} || true
fi
if [ -f "$out/summary.json" ]; then
  "$bin/rths" summary "$out"
fi
if [ -n "$first_failed" ]; then
  echo "run.sh: $first_failed failed first (exit $first_code):" >&2
  if grep -q "For more information, try '--help'" "$out/$first_failed.log"; then
    cat "$out/$first_failed.log" >&2   # clap's whole error: the valid values and the tip too
  else
    grep -h "error" "$out/$first_failed.log" >&2 || tail -n 5 "$out/$first_failed.log" >&2
  fi
  # A peer the clock never saw on the ring: still preparing (alive when the first one failed) or
  # dead (it ended at start-up), told apart.
  for role in "${never_came[@]}"; do
    last="$(grep -v '^[[:space:]]*$' "$out/$role.log" | tail -n 1)"
    if [ -n "${alive_at_failure[$role]:-}" ]; then
      echo "run.sh: $role was not dead but still preparing (its process was alive, not yet on the ring) when plant-sim (the clock) stopped waiting for it after [realtime] start_timeout_s; it last logged: ${last:-nothing yet}. A large model takes longer to prepare: raise start_timeout_s in the config" >&2
    else
      echo "run.sh: $role is not running: it ended at start-up (exit ${codes[$role]:-unknown}); the last lines of $out/$role.log:" >&2
      grep -v '^[[:space:]]*$' "$out/$role.log" | tail -n 5 | sed 's/^/  /' >&2
    fi
  done
  exit "$first_code"
fi
[ $stopping -eq 1 ] && { echo "run.sh: stopped by a signal; results so far in $out" >&2; exit 130; }
echo "results in $out"
