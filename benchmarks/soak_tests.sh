#!/usr/bin/env bash
# Soak the timing-dependent tests: run every DDS, node, bag, console and launch test N times, every other run
# with all cores kept busy by a CPU hog this script starts and stops itself, then print the
# failures per test (from each run's pytest junit xml).
#
#   benchmarks/soak_tests.sh N [extra pytest arguments, e.g. -k tracking or other test files]
#
# Run i (1..N) is a hog run when i is even, so N=20 gives 10 runs under load. The hog is one
# busy loop per core (nproc), at normal priority; it is killed after each run and, by the
# EXIT trap, whatever way the script ends. Per-run xml and logs go to $SOAK_DIR (default: a
# new directory under /tmp). Exit code: 0 when no run had a failing or erroring test.
set -euo pipefail
usage="usage: benchmarks/soak_tests.sh N [pytest args...]"
[[ $# -ge 1 && $1 =~ ^[1-9][0-9]*$ ]] || { echo "$usage" >&2; exit 2; }
N=$1
shift
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
# every test that runs a graph, a node, a server or a child process
TESTS=(test/test_dds.py test/test_node.py test/test_node_bag.py test/test_node_faults.py
       test/test_node_verify.py test/test_bag.py test/test_bag_recorded.py test/test_fuzz.py
       test/test_ros_workstation.py test/test_console.py test/test_console_browser.py test/test_launch.py)
[[ $# -gt 0 ]] && TESTS=("$@")
SOAK_DIR=${SOAK_DIR:-$(mktemp -d /tmp/soak_tests.XXXXXX)}
mkdir -p "$SOAK_DIR"

HOG_PIDS=()
start_hog() {
    local n
    n=$(nproc)
    for ((c = 0; c < n; c++)); do
        (trap - EXIT; while :; do :; done) &
        HOG_PIDS+=("$!")
    done
}
stop_hog() {
    local pid
    for pid in "${HOG_PIDS[@]}"; do
        kill "$pid" 2>/dev/null || true
    done
    for pid in "${HOG_PIDS[@]}"; do
        wait "$pid" 2>/dev/null || true
    done
    HOG_PIDS=()
}
trap stop_hog EXIT
trap 'exit 130' INT TERM

shm() { "$PY" -c 'from suture_perception.ros import ros_env; print(*sorted(p.name for p in ros_env.stale_shm_segments()), sep="\n")'; }
shm >"$SOAK_DIR/shm_before.txt"
echo "soak: $N runs of ${TESTS[*]} (even runs under a $(nproc)-core CPU hog); output in $SOAK_DIR"
for ((i = 1; i <= N; i++)); do
    hog=0
    if ((i % 2 == 0)); then hog=1; start_hog; fi
    t0=$SECONDS
    rc=0
    "$PY" -m pytest -q -p no:cacheprovider -rf --junitxml="$SOAK_DIR/run$i-hog$hog.xml" "${TESTS[@]}" \
        >"$SOAK_DIR/run$i-hog$hog.log" 2>&1 || rc=$?
    stop_hog
    echo "run $i/$N hog=$hog: exit $rc in $((SECONDS - t0)) s: $(tail -n 1 "$SOAK_DIR/run$i-hog$hog.log")"
done
"$PY" - "$SOAK_DIR/shm_before.txt" <<'PY'
import sys
from suture_perception.ros import ros_env
before = set(open(sys.argv[1]).read().split())
left = {p.name for p in ros_env.stale_shm_segments()} - before
print(f"Fast DDS files in /dev/shm left behind by the runs (no live process uses them): {len(left)}")
PY

"$PY" - "$SOAK_DIR" "$N" <<'PY'
import collections, glob, re, sys
import xml.etree.ElementTree as ET

soak_dir, n = sys.argv[1], int(sys.argv[2])
tests = collections.OrderedDict()
runs = {0: 0, 1: 0}
for path in sorted(glob.glob(f"{soak_dir}/run*-hog*.xml")):
    hog = int(re.search(r"hog(\d)", path).group(1))
    runs[hog] += 1
    for case in ET.parse(path).getroot().iter("testcase"):
        name = f"{case.get('classname')}::{case.get('name')}"
        row = tests.setdefault(name, [0, 0, 0])  # runs, failures idle, failures under the hog
        row[0] += 1
        if case.find("failure") is not None or case.find("error") is not None:
            row[1 + hog] += 1
failed = {k: v for k, v in tests.items() if v[1] or v[2]}
print(f"\n{len(tests)} tests, {runs[0]} runs idle + {runs[1]} under the CPU hog")
print("| test | runs | failures idle | failures under hog |\n|---|---|---|---|")
for name, (count, idle, hog) in tests.items():
    print(f"| {name} | {count} | {idle} | {hog} |")
print(f"total failures: {sum(v[1] + v[2] for v in tests.values())}")
sys.exit(1 if failed else 0)
PY
