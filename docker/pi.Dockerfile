# syntax=docker/dockerfile:1
#
# Vehicle image for the Raspberry Pi 4B (arm64, Ubuntu 20.04 + ROS Noetic, Python 3.8): mavros,
# the VRPN client for OptiTrack, the TFLite runtime, and only the workspace packages the vehicle
# runs: gate_sim (frames, spec; its gymnasium parts are not used there), gate_policy (the flight
# node) and gate_bringup (flight.launch). Not gate_td3 (training, torch) and not the
# src/mavros_msgs stand-in: the real mavros_msgs comes with ros-noetic-mavros.
#
# Build (on the Pi, or on a PC with QEMU binfmt / buildx):
#   docker buildx build --platform linux/arm64 -f docker/pi.Dockerfile -t gate-pi:local --load .
# Run: docker/compose.flight.yaml (host network, the Pixhawk's serial device), see
# docs/real_vehicle.md.
#
# The base image is the official multi-platform ros:noetic-ros-base-focal index, pinned by digest
# (from public references; not pulled here: no Docker engine in the development environment).
# `--platform linux/arm64` picks its arm64v8 image.
FROM ros:noetic-ros-base-focal@sha256:72b8bc59035dc0a5b8e07aae28c16caa84192971d72d207c72ed734fb1d5e97d

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ARG DEBIAN_FRONTEND=noninteractive

# ROS apt source with a current signing key. ROS images built before June 2025 carry the ROS key
# that expired on 2025-06-01 (osrf/docker_images#814: `apt-get update` fails with EXPKEYSIG /
# NO_PUBKEY F42ED6FBAB17C654), and Noetic reached end of life in May 2025. The source is
# therefore set up here, whatever the base image has: the key from ros/rosdistro, refused unless
# it has the ROS fingerprint, for packages.ros.org (which keeps the final Noetic packages).
# hadolint ignore=DL3008
RUN rm -f /etc/apt/sources.list.d/ros*.list \
 && apt-get update \
 && apt-get install -y --no-install-recommends ca-certificates curl gnupg2 \
 && curl -fsSL https://raw.githubusercontent.com/ros/rosdistro/master/ros.key -o /tmp/ros.key \
 && gpg --show-keys --with-colons /tmp/ros.key \
      | grep -q '^fpr:*:C1CF6E31E6BADE8868B172B4F42ED6FBAB17C654:' \
 && gpg --dearmor </tmp/ros.key >/usr/share/keyrings/ros-archive-keyring.gpg \
 && echo "deb [signed-by=/usr/share/keyrings/ros-archive-keyring.gpg] http://packages.ros.org/ros/ubuntu focal main" \
      >/etc/apt/sources.list.d/ros1.list \
 && rm -f /tmp/ros.key \
 && rm -rf /var/lib/apt/lists/*

# mavros (+ extras, mavros_msgs), the VRPN client, topic_tools (the vision_pose relay of
# flight.launch), and, spelled out, every ROS / rosdep dependency of the three packages'
# package.xml (tests/test_docker.py checks the list). geographiclib-tools provides the
# geographiclib-get-* scripts that mavros' dataset installer calls.
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
        ros-noetic-mavros ros-noetic-mavros-extras ros-noetic-mavros-msgs \
        ros-noetic-vrpn-client-ros ros-noetic-topic-tools ros-noetic-sensor-msgs \
        ros-noetic-catkin ros-noetic-message-generation ros-noetic-message-runtime \
        ros-noetic-rospy ros-noetic-roslaunch ros-noetic-rosbag ros-noetic-rostest \
        ros-noetic-std-msgs ros-noetic-geometry-msgs ros-noetic-visualization-msgs \
        ros-noetic-rosgraph-msgs \
        python3-numpy python3-yaml python3-matplotlib python3-pip \
        geographiclib-tools wget bzip2 build-essential cmake \
 && rm -rf /var/lib/apt/lists/*

# The GeographicLib geoid / gravity / magnetic datasets mavros needs (downloaded, ~50 MB).
RUN /opt/ros/noetic/lib/mavros/install_geographiclib_datasets.sh

# The TFLite runtime of the flight node (gate_policy.tflite_policy prefers tflite_runtime), for
# the system Python 3.8; numpy 1.24.4 (the last numpy for Python 3.8, the version the core is
# tested with in tests/test_python38.py) replaces focal's 1.17 for it.
RUN pip3 install --no-cache-dir tflite-runtime==2.14.0 numpy==1.24.4 \
 && python3 -c 'import tflite_runtime.interpreter, numpy; assert numpy.__version__ == "1.24.4"'

# Only the vehicle's packages (plus catkin's top-level CMakeLists.txt and the workspace marker).
WORKDIR /ws
COPY .catkin_workspace ./
COPY src/CMakeLists.txt src/
COPY src/gate_sim src/gate_sim
COPY src/gate_policy src/gate_policy
COPY src/gate_bringup src/gate_bringup
# Whitelist as well: whatever else lands in src/ is not built. No tests on the vehicle (the
# test relays of gate_bringup point into tests/, which is not copied).
RUN . /opt/ros/noetic/setup.bash \
 && catkin_make -DCATKIN_WHITELIST_PACKAGES="gate_sim;gate_policy;gate_bringup" \
        -DCATKIN_ENABLE_TESTING=OFF -DCMAKE_BUILD_TYPE=Release

# Every command runs in the workspace's environment (devel space over /opt/ros/noetic).
ENTRYPOINT ["/bin/bash", "-c", ". /ws/devel/setup.bash && exec \"$@\"", "--"]
CMD ["roslaunch", "gate_bringup", "flight.launch", "sim:=false"]
