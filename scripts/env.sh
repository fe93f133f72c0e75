# Source me (bash): `source scripts/env.sh`. Sets up ROS, the catkin devel space and .venv.
# Run `make bootstrap` (scripts/bootstrap.sh) first.
_gate_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ -f "$_gate_root/devel/setup.bash" ]; then
    # Chains the ROS underlay it was built against (/opt/ros/noetic where present).
    source "$_gate_root/devel/setup.bash"
elif [ -f /opt/ros/noetic/setup.bash ]; then
    source /opt/ros/noetic/setup.bash
fi
# Last, so that the venv's python comes first on PATH.
source "$_gate_root/.venv/bin/activate"
unset _gate_root
