# Used by catkin_python_setup() in CMakeLists.txt; do not run it by hand.
from catkin_pkg.python_setup import generate_distutils_setup
from setuptools import setup

setup(**generate_distutils_setup(
    packages=["gate_sim", "gate_sim.core", "gate_sim.envs", "gate_sim.ros", "gate_sim.tools"],
    package_dir={"": "src"},
))
