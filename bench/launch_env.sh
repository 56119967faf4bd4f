# Sourced by bench/launch_ctrlc.sh: WORKSPACE [VENV] as its arguments.
# Sets ws (the colcon workspace), sources the ROS 2 tooling and the workspace, keeps
# discovery on this machine, and defines launch_graph LOG: `ros2 launch` of the shipped
# graph in the background (its pid in $!), output to LOG.
# VENV has the ROS 2 tooling (default .venv, where `make setup` installs
# ../shared/ros2-toolchain; ROS2_TOOLCHAIN names another copy of it).
bench=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
ws=$(cd "$1" && pwd)
venv=$(cd "${2:-$bench/../.venv}" && pwd)
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-89} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
set +u
# shellcheck disable=SC1091
source "${ROS2_TOOLCHAIN:-$bench/../../shared/ros2-toolchain}/env.sh" "$venv" \
  2>/dev/null || source "$venv/bin/activate"
# shellcheck disable=SC1091
source "$ws/install/setup.bash"
set -u -m

launch_graph() {
  # A script's background job has SIGINT ignored, and Python keeps it so: reset it.
  python3 -c "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); os.execvp(sys.argv[1], sys.argv[1:])" \
    ros2 launch deep_learch_ros deep_learch.launch.py > "$1" 2>&1 &
}
