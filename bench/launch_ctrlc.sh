#!/usr/bin/env bash
# Ctrl-C under ros2 launch, N times: launch the shipped graph from a colcon workspace,
# let it run WAIT seconds (the learner training), SIGINT launch, record the seconds
# until launch exits, its exit status, and how each of the 5 processes ended.
#
# Usage: bench/launch_ctrlc.sh WORKSPACE [VENV]     (env: N=20, WAIT=25, ROS_DOMAIN_ID)
# WORKSPACE holds this package built by colcon (install/setup.bash); VENV has the ROS 2
# tooling (default .venv, where `make setup` installs ../shared/ros2-toolchain;
# ROS2_TOOLCHAIN names another copy of it).
set -u
ws=$(cd "$1" && pwd)
venv=$(cd "${2:-$(dirname "$0")/../.venv}" && pwd)
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-89} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
set +u
# shellcheck disable=SC1091
source "${ROS2_TOOLCHAIN:-$(dirname "$0")/../../shared/ros2-toolchain}/env.sh" "$venv" \
  2>/dev/null || source "$venv/bin/activate"
# shellcheck disable=SC1091
source "$ws/install/setup.bash"
set -u -m
for i in $(seq 1 "${N:-20}"); do
  log="$ws/ctrlc_run$i.log"
  # A script's background job has SIGINT ignored, and Python keeps it so: reset it.
  python3 -c "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); os.execvp(sys.argv[1], sys.argv[1:])" \
    ros2 launch deep_learch_ros deep_learch.launch.py > "$log" 2>&1 &
  pid=$!
  sleep "${WAIT:-25}"
  t0=$(date +%s.%N); kill -INT "$pid"; wait "$pid"; rc=$?; t1=$(date +%s.%N)
  echo "run $i: launch rc $rc, $(echo "$t1 - $t0" | bc) s," \
       "$(grep -c 'process has finished cleanly' "$log") clean," \
       "$(grep -c 'process has died' "$log") died," \
       "$(grep -c 'iteration [0-9]*: val_loss' "$log") iterations logged"
done
