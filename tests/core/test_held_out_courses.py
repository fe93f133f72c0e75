"""The held-out courses (issue 20): hand-built courses in src/gate_sim/courses/ marked
``held_out: true``, for evaluation only. Each has a gate >= 50 deg off its approach, one has 10+
gates, all keep every straight segment clear of the other gates' frames; the loader lists them
apart (numpy + PyYAML only; that no training path uses one, the trainer's refusal and the chained
PD flying them: tests/test_held_out_training.py)."""
import math
import os

import pytest

from gate_sim.core import course_file, course_rules
from gate_sim.core.course_file import CourseError, course_from_dict, load_course

HELD_OUT = course_file.held_out_courses()


def test_the_held_out_set_meets_the_brief():
    assert len(HELD_OUT) >= 3, HELD_OUT
    most = 0
    for name, path in HELD_OUT.items():
        c = load_course(name)
        assert c.held_out and c.name == name and c.source == path
        assert os.path.dirname(path) == course_file.courses_dir()
        offs = [abs(math.degrees(o)) for o in c.approach_offsets_rad()]
        assert max(offs) >= 50.0, (name, offs)
        # flyable: every straight segment clears the other gates' frames (the volume, overlaps
        # and the start are checked by Course itself)
        assert course_rules.segment_violations(c, course_file.SEGMENT_CLEARANCE_M) == [], name
        most = max(most, c.n_gates)
    assert most >= 10


def test_the_marking_is_the_file_key_and_the_loader_exposes_it(tmp_path):
    every = course_file.named_courses()
    usable = course_file.named_courses(held_out=False)
    assert set(HELD_OUT) | set(usable) == set(every) and not set(HELD_OUT) & set(usable)
    assert {"single", "slalom", "hairpin"} <= set(usable)
    for name in usable:
        assert not load_course(name).held_out
    # the key round-trips through course_to_yaml and to_dict; a copy elsewhere stays held out
    c = load_course(sorted(HELD_OUT)[0])
    assert c.to_dict()["held_out"] is True and "held_out" not in load_course("slalom").to_dict()
    p = tmp_path / "copy.yaml"
    course_file.save_course(c, str(p))
    assert "held_out: true" in p.read_text() and load_course(str(p)).held_out
    assert "held out" in c.summary().splitlines()[0]
    d = load_course("slalom").to_dict()
    for bad in ("yes", 1, None):
        d["held_out"] = bad
        with pytest.raises(CourseError, match="x.yaml: held_out: must be true or false"):
            course_from_dict(d, "x.yaml")
    d["held_out"] = False
    assert not course_from_dict(d, "x.yaml").held_out
