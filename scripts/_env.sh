# shellcheck shell=bash
# Sourced by the project's commands: the project's paths and its ROS 2 environment.
# Call herding_env_load after scripts/setup has run.
HERDING_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
HERDING_VENV="${HERDING_VENV:-$HERDING_ROOT/.venv}"
HERDING_WS="$HERDING_ROOT/herding_ws"
export HERDING_ROOT HERDING_VENV HERDING_WS

herding_env_load() {
  # shellcheck disable=SC1091
  source "$HERDING_VENV/bin/activate"
  # The wheels install ROS 2 packages into the venv's prefix: let ament and CMake find them.
  export AMENT_PREFIX_PATH="$HERDING_VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
  export CMAKE_PREFIX_PATH="$HERDING_VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
  export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
  if [ -f "$HERDING_WS/install/local_setup.bash" ]; then
    # colcon's scripts read unset variables: do not let a caller's `set -u` stop them.
    local had_u=0
    case $- in *u*) had_u=1; set +u ;; esac
    # shellcheck disable=SC1091
    source "$HERDING_WS/install/local_setup.bash"
    [ "$had_u" = 1 ] && set -u
  fi
  return 0
}
