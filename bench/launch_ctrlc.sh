#!/usr/bin/env bash
# Ctrl-C under ros2 launch, N times: launch the shipped graph from a colcon workspace,
# let it run WAIT seconds (the learner training), SIGINT launch, record the seconds
# until launch exits, its exit status, and how each of the 5 processes ended.
#
# Usage: bench/launch_ctrlc.sh WORKSPACE [VENV]     (env: N=20, WAIT=25, ROS_DOMAIN_ID)
# WORKSPACE holds this package built by colcon (install/setup.bash); VENV: see
# bench/launch_env.sh.
set -u
# shellcheck source=bench/launch_env.sh
source "$(dirname "$0")/launch_env.sh"
for i in $(seq 1 "${N:-20}"); do
  log="$ws/ctrlc_run$i.log"
  launch_graph "$log"
  pid=$!
  sleep "${WAIT:-25}"
  t0=$(date +%s.%N); kill -INT "$pid"; wait "$pid"; rc=$?; t1=$(date +%s.%N)
  echo "run $i: launch rc $rc, $(echo "$t1 - $t0" | bc) s," \
       "$(grep -c 'process has finished cleanly' "$log") clean," \
       "$(grep -c 'process has died' "$log") died," \
       "$(grep -c 'iteration [0-9]*: val_loss' "$log") iterations logged"
done
