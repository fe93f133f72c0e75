"""gate_td3: TD3 training, evaluation and TFLite export for the gate task (docs/training.md).

Importing the package sets ``OMP_WAIT_POLICY=PASSIVE`` (unless the environment sets it) before
torch loads: with the trainer's 2 torch threads, OpenMP workers then sleep instead of spinning
while they wait, so a second busy process on these 2 cores no longer makes each update several
times slower (docs/training.md, "Threads"). libgomp reads the variable once, when torch loads;
``OMP_WAIT_POLICY_SET`` says whether this import came early enough.
"""
import os
import sys

#: True when the wait policy was set (or given) before torch was loaded in this process
OMP_WAIT_POLICY_SET = "torch" not in sys.modules or "OMP_WAIT_POLICY" in os.environ
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
