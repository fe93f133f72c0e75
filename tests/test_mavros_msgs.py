"""mavros_msgs (our stand-in src/mavros_msgs, or the real one where installed) is wire-compatible
with mavros 1.x: the md5sums of the five types the flight stack uses match mavros's.

Needs the devel space sourced (``make test`` does; ``source scripts/env.sh`` by hand).
"""
import importlib

import pytest

EXPECTED_MD5 = {
    ("msg", "State"): "65cd0a9fff993b062b91e354554ec7e9",
    ("msg", "ExtendedState"): "ae780b1800fe17b917369d21b90058bd",
    ("msg", "PositionTarget"): "dedb0081aaf8cb20209737746bb49117",
    ("srv", "CommandBool"): "e09abbb4e5bae6b558e5010966eb6e9e",
    ("srv", "SetMode"): "e4f18fa93379f9ff1780d270ce110203",
}


def _module(kind):
    try:
        return importlib.import_module("mavros_msgs." + kind)
    except ImportError as e:
        pytest.fail("mavros_msgs.%s is not importable (%s): build the workspace (make bootstrap) "
                    "and source scripts/env.sh" % (kind, e))


@pytest.mark.parametrize("kind,name", sorted(EXPECTED_MD5))
def test_md5sum_matches_mavros(kind, name):
    cls = getattr(_module(kind), name)
    assert cls._type == "mavros_msgs/" + name
    assert cls._md5sum == EXPECTED_MD5[(kind, name)]


def test_px4_mode_constants():
    State = _module("msg").State
    assert State.MODE_PX4_OFFBOARD == "OFFBOARD"
    assert State.MODE_PX4_LOITER == "AUTO.LOITER"
    SetMode = _module("srv").SetMode
    req = SetMode._request_class(custom_mode="OFFBOARD")
    assert req.base_mode == 0 and req.custom_mode == "OFFBOARD"
