"""Parity fixtures of the simulator (record.py) and their replay (test_parity.py)."""
