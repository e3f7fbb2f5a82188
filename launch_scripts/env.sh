# Source this file (bash or zsh) to use the project's ROS 2 environment in the current shell:
#   source launch_scripts/env.sh
# It activates .venv and overlays the colcon-built v2x_msgs from build/colcon/install.
# The variables are set here directly because colcon's install/setup.bash fails under
# `set -u`, which the project's scripts use. Run launch_scripts/setup.sh first.

if [ -n "${BASH_SOURCE:-}" ]; then
  _v2x_here="${BASH_SOURCE[0]}"
else
  _v2x_here="${(%):-%x}"
fi
V2X_ROOT="$(cd "$(dirname "$_v2x_here")/.." && pwd)"
unset _v2x_here
export V2X_ROOT

_v2x_venv="$V2X_ROOT/.venv"
_v2x_install="$V2X_ROOT/build/colcon/install/v2x_msgs"
if [ ! -x "$_v2x_venv/bin/python" ] || [ ! -d "$_v2x_install" ]; then
  echo "env.sh: $V2X_ROOT is not set up; run launch_scripts/setup.sh first" >&2
  unset _v2x_venv _v2x_install
  return 1 2> /dev/null || exit 1
fi

# Prepends $2 to the path-list variable named $1 unless it is already there.
_v2x_prepend() {
  eval "_v2x_cur=\${$1:-}"
  case ":$_v2x_cur:" in
    *":$2:"*) ;;
    *) if [ -n "$_v2x_cur" ]; then export "$1=$2:$_v2x_cur"; else export "$1=$2"; fi ;;
  esac
  unset _v2x_cur
}

export VIRTUAL_ENV="$_v2x_venv"
_v2x_prepend PATH "$_v2x_venv/bin"
_v2x_prepend AMENT_PREFIX_PATH "$_v2x_venv"
_v2x_prepend AMENT_PREFIX_PATH "$_v2x_install"
_v2x_prepend CMAKE_PREFIX_PATH "$_v2x_venv"
_v2x_prepend CMAKE_PREFIX_PATH "$_v2x_install"
# The wheels' own libraries are found by the ros_wheels_bootstrapper .pth hook (it re-execs
# Python with LD_LIBRARY_PATH set); the generated v2x_msgs typesupport libraries are not.
_v2x_prepend LD_LIBRARY_PATH "$_v2x_venv/lib"
_v2x_prepend LD_LIBRARY_PATH "$_v2x_install/lib"
# The bridge package (bridge_py/v2x_bridge), importable without installing it.
_v2x_prepend PYTHONPATH "$V2X_ROOT/bridge_py"
for _v2x_sp in "$_v2x_install"/lib/python3.12/site-packages "$_v2x_install"/local/lib/python3.12/dist-packages; do
  if [ -d "$_v2x_sp" ]; then _v2x_prepend PYTHONPATH "$_v2x_sp"; fi
done
export ROS_DISTRO=jazzy
export ROS_VERSION=2
export ROS_PYTHON_VERSION=3
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# Fast DDS heartbeats every 100 ms instead of 3 s, so that a node joining late gets the
# transient-local map and states at once (see the file).
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$V2X_ROOT/launch_scripts/fastdds_profile.xml}"
unset _v2x_venv _v2x_install _v2x_sp
unset -f _v2x_prepend
