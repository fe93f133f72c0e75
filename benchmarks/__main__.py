"""``python -m benchmarks``: see :mod:`benchmarks.suite`; ``python -m benchmarks --paper ...`` is
``python -m benchmarks.paper ...`` (the paper run, docs/benchmarks.md), ``python -m benchmarks
--results [--quick]`` is :mod:`benchmarks.results` (``make results``, docs/results.md)."""
import sys

if sys.argv[1:2] == ["--paper"]:
    from benchmarks.paper import main

    sys.exit(main(sys.argv[2:]))
if sys.argv[1:2] == ["--results"]:
    from benchmarks.results import main

    sys.exit(main(sys.argv[2:]))

from benchmarks.suite import main  # noqa: E402

sys.exit(main())
