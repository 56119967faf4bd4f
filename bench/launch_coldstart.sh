#!/usr/bin/env bash
# The first launch after a build: seconds from `ros2 launch` until the learner logs its
# first iteration, with the workspace's numba cache removed (cold) and then kept (warm),
# and how Ctrl-C ends each launch (3 s after that iteration).
#
# Usage: bench/launch_coldstart.sh WORKSPACE [VENV]     (env: ROS_DOMAIN_ID)
# WORKSPACE holds this package built by colcon (install/setup.bash); VENV as for
# bench/launch_ctrlc.sh. The cold run deletes install/**/__pycache__/*.nbi and *.nbc.
set -u
ws=$(cd "$1" && pwd)
venv=$(cd "${2:-$(dirname "$0")/../.venv}" && pwd)
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-88} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
set +u
# shellcheck disable=SC1091
source "${ROS2_TOOLCHAIN:-$(dirname "$0")/../../shared/ros2-toolchain}/env.sh" "$venv" \
  2>/dev/null || source "$venv/bin/activate"
# shellcheck disable=SC1091
source "$ws/install/setup.bash"
set -u -m
for run in cold warm; do
  [ "$run" = cold ] && find "$ws/install" \( -name '*.nbi' -o -name '*.nbc' \) -delete
  log="$ws/coldstart_$run.log"
  t0=$(date +%s.%N)
  # A script's background job has SIGINT ignored, and Python keeps it so: reset it.
  python3 -c "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); os.execvp(sys.argv[1], sys.argv[1:])" \
    ros2 launch deep_learch_ros deep_learch.launch.py > "$log" 2>&1 &
  pid=$!
  for _ in $(seq 1 240); do
    grep -q 'iteration 1:' "$log" && break
    sleep 0.5
  done
  t1=$(date +%s.%N)
  sleep 3
  t2=$(date +%s.%N); kill -INT "$pid"; wait "$pid"; rc=$?; t3=$(date +%s.%N)
  echo "$run: first iteration after $(echo "$t1 - $t0" | bc) s;" \
       "Ctrl-C: launch rc $rc in $(echo "$t3 - $t2" | bc) s," \
       "$(grep -c 'process has finished cleanly' "$log") clean"
done
