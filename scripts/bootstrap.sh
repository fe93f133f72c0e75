#!/usr/bin/env bash
# Set up the workspace: ROS 1 (Noetic), the Python venv (.venv) and the catkin build.
# Idempotent; when everything is in place it takes about a second. pip runs only when
# requirements.txt changed (stamp in .venv); BOOTSTRAP_FORCE=1 runs it anyway.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
VENV="$ROOT/.venv"
LOGS="$ROOT/logs"
FORCE="${BOOTSTRAP_FORCE:-0}"

say() { printf '[bootstrap] %s\n' "$*"; }
die() { printf '[bootstrap] ERROR: %s\n' "$*" >&2; exit 1; }
# run_logged NAME CMD...: run quietly into logs/NAME.log, show its tail on failure.
run_logged() {
    local name="$1"; shift
    mkdir -p "$LOGS"
    if ! "$@" >"$LOGS/$name.log" 2>&1; then
        tail -n 40 "$LOGS/$name.log" >&2
        die "$name failed (full log: logs/$name.log)"
    fi
}

# /usr/bin/python3 >= 3.11: the venv is made from it (Debian's rospy must stay visible) and the
# training pins (numpy 2.4.6, torch 2.13) need 3.11. Checked before apt runs (where it exists)
# and again after (Debian 12's apt packages bring it).
check_python() {
    if [[ ! -x /usr/bin/python3 ]]; then
        [[ ${1:-} == maybe ]] && return 0
        die "/usr/bin/python3 is missing: install Debian 12's python3 (3.11; sudo apt-get install python3 python3-venv)"
    fi
    local v
    v="$(/usr/bin/python3 -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
    if ! /usr/bin/python3 -c 'import sys; sys.exit(sys.version_info < (3, 11))'; then
        die "/usr/bin/python3 is Python $v; bootstrap needs >= 3.11 (the venv is made from the" \
            "system Python, whose rospy it uses, and numpy 2.4.6 / torch 2.13 need 3.11). Use" \
            "Debian 12 or newer, or on an older system (Ubuntu 20.04 with ROS Noetic: Python 3.8)" \
            "the workstation image: docker build -f docker/workstation.Dockerfile ."
    fi
    say "python: /usr/bin/python3 is Python $v"
    python_checked=1
}
python_checked=0
check_python maybe

# ROS 1 Noetic-era Debian 12 packages (used only where /opt/ros/noetic is absent).
APT_PACKAGES=(
    ros-core-dev python3-rospy python3-roslaunch python3-rostest python3-rosbag
    ros-geometry-msgs python3-geometry-msgs python3-std-msgs python3-visualization-msgs
    python3-sensor-msgs
    catkin ros-message-generation rosbash python3-venv
)

# --- 1. ROS -------------------------------------------------------------------------------
if [[ -f /opt/ros/noetic/setup.bash ]]; then
    set +u; source /opt/ros/noetic/setup.bash; set -u
    say "ROS: /opt/ros/noetic"
else
    ros_ok=1
    for cmd in roscore catkin_make roslaunch rostest; do
        command -v "$cmd" >/dev/null 2>&1 || ros_ok=0
    done
    /usr/bin/python3 - <<'PY' || ros_ok=0
import importlib.util as u, sys
mods = ("rospy", "rostest", "rosbag", "catkin_pkg", "genpy", "std_msgs", "geometry_msgs",
        "visualization_msgs", "sensor_msgs", "ensurepip")
sys.exit(any(u.find_spec(m) is None for m in mods))
PY
    if [[ $ros_ok == 1 ]]; then
        say "ROS: Debian packages present"
    else
        say "ROS: installing Debian packages with apt-get (minutes)"
        SUDO=""
        [[ $(id -u) -eq 0 ]] || SUDO="sudo"
        export DEBIAN_FRONTEND=noninteractive
        run_logged apt-get-update $SUDO apt-get update
        run_logged apt-get-install $SUDO apt-get install -y --no-install-recommends "${APT_PACKAGES[@]}"
    fi
fi

# --- 1b. a virtual display for the render tests (Ursina's human window under Xvfb) ----------
if ! command -v xvfb-run >/dev/null 2>&1; then
    say "xvfb: installing with apt-get (render tests)"
    SUDO=""
    [[ $(id -u) -eq 0 ]] || SUDO="sudo"
    export DEBIAN_FRONTEND=noninteractive
    run_logged apt-get-update $SUDO apt-get update
    run_logged apt-get-xvfb $SUDO apt-get install -y --no-install-recommends xvfb xauth
fi

# --- 2. venv ------------------------------------------------------------------------------
[[ $python_checked == 1 ]] || check_python
if [[ ! -x "$VENV/bin/python" ]] || ! grep -qs '^include-system-site-packages *= *true' "$VENV/pyvenv.cfg"; then
    say "venv: creating .venv (/usr/bin/python3, --system-site-packages)"
    /usr/bin/python3 -m venv --clear --system-site-packages "$VENV"
fi
PY="$VENV/bin/python"

# --- 3. pip requirements ------------------------------------------------------------------
req_stamp="$VENV/.requirements.sha256"
req_hash="$( { sha256sum requirements.txt requirements-render.txt; "$PY" -c 'import sys; print(sys.version)'; } | sha256sum | cut -d' ' -f1)"
if [[ $FORCE == 1 || ! -f $req_stamp || $(<"$req_stamp") != "$req_hash" ]]; then
    # torch first, the CPU build (a local wheel, TORCH_INDEX_URL or PyTorch's CPU index: it
    # says which before downloading); requirements.txt's pin is then satisfied
    "$ROOT/scripts/install_torch.sh" "$PY"
    say "pip: requirements.txt and requirements-render.txt (minutes on a fresh venv)"
    run_logged pip-requirements "$PY" -m pip install --disable-pip-version-check -r requirements.txt
    # The workstation also gets the render extras (Ursina scene, MP4 replay); the packages
    # themselves import them only when present, so the vehicle can do without.
    run_logged pip-render "$PY" -m pip install --disable-pip-version-check -r requirements-render.txt
    echo "$req_hash" >"$req_stamp"
else
    say "pip: requirements up to date"
fi

# --- 3b. mavros_msgs stand-in -------------------------------------------------------------
# src/mavros_msgs is a wire-compatible subset of mavros 1.x's mavros_msgs (mavros is not packaged
# for Debian). Where a real mavros_msgs is installed (the vehicle: ros-noetic-mavros-msgs) it
# must win, so ours gets a CATKIN_IGNORE and its stale devel outputs are removed; otherwise the
# CATKIN_IGNORE is removed and ours is built. The search leaves this workspace out.
mavros_ignore="$ROOT/src/mavros_msgs/CATKIN_IGNORE"
real_mavros_msgs=""
for d in /opt/ros/noetic/share/mavros_msgs /usr/share/mavros_msgs; do
    if [[ -f $d/package.xml ]]; then real_mavros_msgs="$d"; break; fi
done
if [[ -z $real_mavros_msgs ]] && command -v rospack >/dev/null 2>&1; then
    rpp="$(printf '%s' "${ROS_PACKAGE_PATH:-}" | tr ':' '\n' | { grep -v "^$ROOT\(/\|$\)" || true; } | paste -sd: -)"
    found="$(ROS_PACKAGE_PATH="$rpp" rospack find mavros_msgs 2>/dev/null || true)"
    if [[ -n $found && $found != "$ROOT"/* ]]; then real_mavros_msgs="$found"; fi
fi
if [[ -d $ROOT/src/mavros_msgs ]]; then
    if [[ -n $real_mavros_msgs ]]; then
        if [[ ! -f $mavros_ignore ]]; then
            echo "real mavros_msgs installed at $real_mavros_msgs (written by scripts/bootstrap.sh)" >"$mavros_ignore"
            rm -rf "$ROOT"/devel/{lib/python3/dist-packages,share,include,share/common-lisp/ros,share/gennodejs/ros,share/roseus/ros}/mavros_msgs \
                "$ROOT/devel/lib/pkgconfig/mavros_msgs.pc"
        fi
        say "mavros_msgs: using $real_mavros_msgs (src/mavros_msgs ignored)"
    else
        rm -f "$mavros_ignore"
        say "mavros_msgs: none installed, building the stand-in src/mavros_msgs"
    fi
fi

# --- 4. catkin_make -----------------------------------------------------------------------
# Always run: a no-op catkin_make takes about half a second, and it re-runs cmake by itself
# when a package is added or a CMakeLists.txt/package.xml changes. Python sources are used in
# place (the devel space relays to src/).
say "catkin: catkin_make (log: logs/catkin_make.log)"
set +u; source "$VENV/bin/activate"; set -u
start=$SECONDS
run_logged catkin_make catkin_make -DPYTHON_EXECUTABLE="$PY"
say "catkin: done in $((SECONDS - start)) s"

say "ready (shell: source scripts/env.sh)"
