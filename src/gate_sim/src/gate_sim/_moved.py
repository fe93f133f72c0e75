"""The deprecated flat module paths of issue 18 (``gate_sim.course``, ``gate_sim.spec``, ...):
:func:`moved` makes an old module stand for its new one(s) and warns once.

docs/layout.md has the old -> new table. Python 3.8-compatible, numpy-free.
"""
import importlib
import runpy
import sys
import warnings


def moved(old, *new):
    """Warn (DeprecationWarning, once: on the old module's first import) and make module ``old``
    stand for ``new``: one new module replaces ``old`` in ``sys.modules`` (the same object, so
    every name, private ones and monkeypatching included); several (a split module) have all
    their names copied into ``old``. Returns the module that ``old`` now is. Run as a script
    (``python -m gate_sim.sim_params``), a one-module shim runs its new module as ``__main__``."""
    warnings.warn("%s is deprecated (issue 18): import %s instead (docs/layout.md)"
                  % (old, " / ".join(new)), DeprecationWarning, stacklevel=3)
    if old == "__main__" and len(new) == 1:
        runpy.run_module(new[0], run_name="__main__", alter_sys=True)
        return sys.modules[old]
    mods = [importlib.import_module(n) for n in new]
    if len(mods) == 1:
        sys.modules[old] = mods[0]
        return mods[0]
    shim = sys.modules[old]
    for m in mods:
        shim.__dict__.update((k, v) for k, v in vars(m).items()
                             if not (k.startswith("__") and k.endswith("__")))
    return shim
