# syntax=docker/dockerfile:1
#
# Workstation / CI image of the gate workspace: training (CPU torch), TFLite export (litert-torch),
# the gymnasium env with the Ursina render mode, the catkin workspace and `make test`.
#
#   docker build -f docker/workstation.Dockerfile -t gate-workstation .
#   docker run --rm gate-workstation                       # make test (the default command)
#   docker run --rm -it -v "$PWD/runs:/ws/runs" gate-workstation make train ARGS="--run-dir runs/r1"
#   docker build --build-arg RUN_TESTS=1 ...               # also run `make test` while building
#
# Why Debian 12 and not ros:noetic (Ubuntu 20.04): the workspace's pins (requirements.txt:
# numpy 2.4.6, torch 2.13, litert-torch) need Python >= 3.10/3.11, and Ubuntu 20.04's python3 is
# 3.8, which cannot install them as pinned. Debian 12 (Python 3.11) packages ROS 1 Noetic-era
# ros_comm (rospy, roslaunch, rostest, rosbag, catkin, message generation) in its own archive,
# and that is exactly the set-up that scripts/bootstrap.sh installs and that `make test` runs on
# in development and CI, so this image reproduces it instead of inventing a second one. mavros
# is not packaged for Debian: the workspace's wire-compatible stand-in src/mavros_msgs is built
# (bootstrap.sh decides). The vehicle image (docker/pi.Dockerfile) is the ros:noetic one.
#
# Base images are pinned by digest (from public references; see docs/real_vehicle.md, "Not run
# here": these images have not been built in the development environment, which has no Docker
# engine).

# tests/test_python38.py runs the numpy core under CPython 3.8.18 (the vehicle's Python); it
# looks for it at ~/.pyenv/versions/3.8.18. Taken from the official image of the same Debian.
FROM python:3.8.18-slim-bookworm@sha256:e796941013b10bb53a0924d8705485a1afe654bbbc6fe71d32509101e44b6414 AS py38

FROM debian:12.8@sha256:10901ccd8d249047f9761845b4594f121edef079cfd8224edebd9ea726f0a7f6

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ARG DEBIAN_FRONTEND=noninteractive
# 1: install requirements-render.txt (ursina + panda3d, imageio-ffmpeg: Ursina frames, MP4 replays)
ARG WITH_RENDER=1
# 1: run `make test` as a build step too (needs network for the cached .venv38 / .venv-tflite)
ARG RUN_TESTS=0

# Debian packages: the list of scripts/bootstrap.sh (APT_PACKAGES) plus, spelled out, the Debian
# packages of every ROS dependency in src/*/package.xml (tests/test_docker.py checks this), the
# build tools, the X11/GL libraries panda3d loads (software offscreen renderer; a window when
# run with an X display) and the shared libraries of the copied CPython 3.8 (below).
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
        ros-core-dev python3-rospy python3-roslaunch python3-rostest python3-rosbag \
        ros-geometry-msgs python3-geometry-msgs python3-std-msgs python3-visualization-msgs \
        python3-sensor-msgs \
        catkin ros-message-generation rosbash python3-venv \
        ros-message-runtime python3-rosgraph-msgs python3-genpy ros-std-msgs \
        python3-catkin-pkg python3-topic-tools \
        build-essential cmake make ca-certificates git \
        libx11-6 libgl1 \
        libssl3 libffi8 libsqlite3-0 libbz2-1.0 liblzma5 zlib1g libexpat1 libuuid1 \
        libreadline8 libncursesw6 libgdbm6 \
 && rm -rf /var/lib/apt/lists/*

# CPython 3.8.18 for tests/test_python38.py, under /usr/local (libpython via ldconfig). Only the
# versioned python3.8 stays on PATH, so `python3` remains Debian's 3.11.
COPY --from=py38 /usr/local/ /usr/local/
RUN find /usr/local/bin -mindepth 1 ! -name python3.8 -delete \
 && ldconfig \
 && mkdir -p /root/.pyenv/versions/3.8.18/bin \
 && ln -s /usr/local/bin/python3.8 /root/.pyenv/versions/3.8.18/bin/python \
 && /root/.pyenv/versions/3.8.18/bin/python -c 'import sys, ssl, venv; assert sys.version_info[:3] == (3, 8, 18)'

WORKDIR /ws

# The venv first (its own layer: it changes only with the requirements files). As bootstrap.sh
# makes it: /usr/bin/python3, --system-site-packages (Debian's rospy, catkin_pkg). torch is the
# CPU build from PyTorch's index (a plain PyPI `torch` is the multi-GB CUDA build); bootstrap.sh
# then finds torch==2.13.0 satisfied.
COPY requirements.txt requirements-render.txt ./
RUN /usr/bin/python3 -m venv --system-site-packages /ws/.venv \
 && /ws/.venv/bin/pip install --no-cache-dir --disable-pip-version-check \
        --index-url https://download.pytorch.org/whl/cpu "$(grep -E '^torch==' requirements.txt | tr -d '[:space:]')" \
 && /ws/.venv/bin/pip install --no-cache-dir --disable-pip-version-check -r requirements.txt \
 && if [ "$WITH_RENDER" = 1 ]; then \
        /ws/.venv/bin/pip install --no-cache-dir --disable-pip-version-check -r requirements-render.txt; \
    fi

# The workspace (see .dockerignore: no venvs, build outputs or logs from the host), built by the
# same script as on a development machine: apt is skipped (all present), pip finds everything
# installed, catkin_make builds every package (src/mavros_msgs stand-in included).
COPY . .
RUN bash scripts/bootstrap.sh \
 && if [ "$RUN_TESTS" = 1 ]; then make test; fi

# Headless by default: Ursina frames come from the software renderer, no display needed.
ENV GATE_SIM_RENDERER=auto
CMD ["make", "test"]
