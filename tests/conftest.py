"""Make src/*/src importable without sourcing devel/setup.bash.

Appended, not prepended: when the devel space is sourced its ``gate_sim`` (which adds the
generated ``gate_sim.msg``/``gate_sim.srv``) wins. Kept Python 3.8-compatible.
"""
import sys
from pathlib import Path

for _src in sorted((Path(__file__).resolve().parents[1] / "src").glob("*/src")):
    if str(_src) not in sys.path:
        sys.path.append(str(_src))
