"""Benchmarks of the whole stack: ``python -m benchmarks [--quick] [--train] [--only TEXT]``
(``make bench``), one markdown table; see docs/benchmarks.md.

:mod:`.table` runs and prints rows; :mod:`.sim`, :mod:`.learning`, :mod:`.bridge` and
:mod:`.latency` define them; :mod:`.suite` is the command. Library code never imports this package.
"""
import gate_td3  # noqa: F401  (before torch loads: OpenMP's passive wait policy, gate_td3/__init__)
