#!/usr/bin/env bash
# The cost of `eval` on one core and on two, of the oracle as the arena
# grows (in seconds, and in instructions by valgrind's callgrind), and of
# `reproduce --budget full` serially and two rows at a time, measured side
# by side in one run by `/usr/bin/time` into
# docs/results/bench/*.json (docs/results.md, "Evaluation on every core"):
#   cargo build --release && bash docs/results/bench/make.sh [PART...]
# PART is eval, sitl, oracle or reproduce (the last takes about 11 minutes
# here); none runs them all. Measure the parts compared with each other in
# one run.
# Each JSON holds the command, its wall and CPU seconds and its peak
# resident memory. The evaluations themselves are deterministic; the times
# depend on the machine and on what else runs on it.
set -euo pipefail
cd "$(dirname "$0")/../../.."
tfdqn=${TFDQN:-target/release/tfdqn}
out=docs/results/bench
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
parts=${*:-eval sitl oracle reproduce}
# want PART: whether this run measures PART.
want() {
    [[ " $parts " == *" $1 "* ]]
}

# measure NAME ARGS...: run `tfdqn ARGS...` under /usr/bin/time into NAME.json.
measure() {
    local name=$1
    shift
    /usr/bin/time -o "$out/$name.json" -f "{\"command\": \"tfdqn $*\", \"wall_s\": %e, \"user_s\": %U, \"sys_s\": %S, \"max_rss_kb\": %M}" \
        "$tfdqn" "$@" >/dev/null
}

# One evaluation on one thread and on two: the same JSON, bit for bit.
if want eval; then
    for jobs in 1 2; do
        measure "eval-oracle-paper-n5-jobs-$jobs" eval --scenario paper-n5 --policy oracle \
            --episodes 100 --seed 0 --quiet --jobs "$jobs" --json "$tmp/jobs-$jobs.json"
    done
    cmp "$tmp/jobs-1.json" "$tmp/jobs-2.json"
fi

# A lockstep SITL batch in one session and in two at once (`sitl run
# --jobs`): the same metrics (only the link counters, each session's summed,
# differ).
if want sitl; then
    for jobs in 1 2; do
        measure "sitl-run-paper-n5-jobs-$jobs" sitl run --scenario paper-n5 --policy policies/paper-n5.tfdqn \
            --episodes 40 --seed 0 --quiet --jobs "$jobs" --json "$tmp/sitl-$jobs.json"
    done
    python3 -c 'import json, sys; a, b = (json.load(open(f)) for f in sys.argv[1:]); a.pop("sitl"); b.pop("sitl"); sys.exit(a != b)' \
        "$tmp/sitl-1.json" "$tmp/sitl-2.json"
fi

# The oracle on paper-n5's buildings and roads in arenas of growing side
# (the lattice of roads covers the whole side), 4 episodes on one thread.
if want oracle; then
    for side in 100 200 400 1000; do
        sed "s/^side_m = 100.0/side_m = $side.0/" scenarios/paper-n5.toml >"$tmp/side-$side.toml"
        measure "oracle-side-$side" eval --scenario "$tmp/side-$side.toml" --policy oracle \
            --episodes 4 --seed 0 --quiet --jobs 1 --json "$tmp/side-$side.json"
    done
    # The same planning as instructions executed, by callgrind: repeatable where
    # the times are not. One episode per side, and each side's count over the
    # count at 100 m.
    for side in 100 400 1000; do
        valgrind --tool=callgrind --callgrind-out-file="$tmp/callgrind-$side.out" \
            "$tfdqn" eval --scenario "$tmp/side-$side.toml" --policy oracle --episodes 1 --seed 0 \
            --quiet --jobs 1 --json "$tmp/count-$side.json" 2>"$tmp/callgrind-$side.txt" >/dev/null
    done
    python3 - "$tmp" >"$out/oracle-instructions.json" <<'PY'
import json, re, sys
counts = {}
for side in (100, 400, 1000):
    text = open(f"{sys.argv[1]}/callgrind-{side}.txt").read()
    counts[side] = int(re.search(r"Collected : (\d+)", text).group(1))
rows = [{"side_m": s, "instructions": n, "of_100_m": n / counts[100]} for s, n in counts.items()]
command = "valgrind --tool=callgrind tfdqn eval --scenario SIDE.toml --policy oracle --episodes 1 --seed 0 --jobs 1"
print(json.dumps({"command": command, "rows": rows}))
PY
fi

# Table II's six rows trained one after another and two at a time: the
# same blobs (tests/train.rs compares the tables too), in less wall
# time.
if want reproduce; then
    for jobs in 1 2; do
        measure "reproduce-full-jobs-$jobs" reproduce --budget full --quiet --jobs "$jobs" \
            --out "$tmp/reproduce-$jobs"
    done
    for row in paper-n3 paper-n5 paper-n7 paper-n3-to-n5 paper-n5-to-n7 paper-n3-to-n7; do
        cmp "$tmp/reproduce-1/$row/policy.tfdqn" "$tmp/reproduce-2/$row/policy.tfdqn"
    done
fi

echo "wrote $out/*.json"
