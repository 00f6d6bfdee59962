# Source me: the venv plus the colcon workspace built into install/.
_ws="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$_ws/scripts/venv_ros.sh"
source "$_ws/install/setup.bash"
export PATH="$_ws/install/energy_planner/lib/energy_planner:$PATH"
unset _ws
