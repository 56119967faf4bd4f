#!/usr/bin/env bash
# The first launch after a build: seconds from `ros2 launch` until the learner logs its
# first iteration, with the workspace's numba cache removed (cold) and then kept (warm),
# and how Ctrl-C ends each launch (3 s after that iteration).
#
# Usage: bench/launch_coldstart.sh WORKSPACE [VENV]     (env: ROS_DOMAIN_ID)
# WORKSPACE holds this package built by colcon (install/setup.bash); VENV: see
# bench/launch_env.sh. The cold run deletes install/**/__pycache__/*.nbi and *.nbc.
set -u
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-88}
# shellcheck source=bench/launch_env.sh
source "$(dirname "$0")/launch_env.sh"
for run in cold warm; do
  [ "$run" = cold ] && find "$ws/install" \( -name '*.nbi' -o -name '*.nbc' \) -delete
  log="$ws/coldstart_$run.log"
  t0=$(date +%s.%N)
  launch_graph "$log"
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
