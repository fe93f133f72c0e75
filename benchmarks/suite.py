"""The ``make bench`` table: ``python -m benchmarks [--quick] [--train] [--only TEXT] [--list]``.

Rows in order: simulator (:mod:`.sim`), TD3 updates and TFLite inference (:mod:`.learning`), ROS
bridge (:mod:`.bridge`; a private roscore + gate_sim node is started unless ``--no-ros``), node
latency (:mod:`.latency`), end-to-end flight latency (:mod:`.e2e`; its own master in a network
namespace) and, with ``--train`` / ``--train-ros``, time to 95 % success; with
``--course`` (``--course-train``) the race-course goal rows (:mod:`.course`). Rows that cannot
run here are listed as skipped, with the reason (docs/benchmarks.md).
"""
from __future__ import annotations

import argparse
import sys

from . import learning, sim, table


def register_all(train=False, train_ros=False, seeds=(0,), max_minutes=15.0):
    """Register every row of the table (the bridge and latency rows guarded: a missing
    dependency or an unreachable node makes them skipped rows)."""
    sim.register_rows()
    learning.register_rows()
    table.register_module_rows("benchmarks.bridge", "bridge", "bridge")
    table.register_module_rows("benchmarks.latency", "node latency", "policy")
    table.register_module_rows("benchmarks.e2e", "e2e latency", "policy")
    learning.register_train_rows(train, train_ros, seeds, max_minutes)


def private_graph(disabled):
    """The bridge rows need a lockstep gate_sim node: start a private roscore + node for the
    run when none is reachable (``--no-ros`` skips those rows instead)."""
    if disabled:
        return None
    try:
        from gate_td3.bridge_env import ensure_ros_node

        from . import bridge

        if bridge.node_reachable():
            return None
        graph = bridge.PrivateGraph().start()
        ensure_ros_node("gate_bench")
        print("(bridge rows: started roscore %s and a lockstep gate_sim node)" % graph.uri)
        return graph
    except Exception as e:  # no ROS here: the rows say they were skipped
        print("(bridge rows: no ROS graph: %s)" % e)
        return None


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m benchmarks",
                                description="Benchmarks of the whole stack (make bench).")
    p.add_argument("--quick", action="store_true", help="0.25 s per row instead of 1.5 s")
    p.add_argument("--seconds", type=float, default=None, help="time per row (overrides --quick)")
    p.add_argument("--only", default=None, help="run only rows whose name contains this text")
    p.add_argument("--train", action="store_true",
                   help="also time the default preset to 95%% success")
    p.add_argument("--train-ros", action="store_true", help="the same through the ROS bridge")
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--max-minutes", type=float, default=15.0)
    p.add_argument("--list", action="store_true", help="list the registered rows and exit")
    p.add_argument("--no-ros", action="store_true",
                   help="do not start a private roscore + gate_sim node for the bridge rows")
    p.add_argument("--course", action="store_true",
                   help="only the course evaluation table: random 5- and 10-gate courses (the "
                        "wide generator and v1), shipped and held-out courses, gates off their "
                        "survey, the second plant; a column per actor and the chained PD")
    p.add_argument("--course-train", action="store_true",
                   help="with --course: first train the course preset to 95%% completion")
    p.add_argument("--course-policy", action="append", default=None, metavar="PATH",
                   help="a course actor (repeatable; default: the latest course run's "
                        "actor.tflite)")
    p.add_argument("--course-episodes", type=int, default=1000)
    p.add_argument("--course-minutes", type=float, default=20.0,
                   help="--course-train's wall-time limit")
    args = p.parse_args(argv)
    if args.course_train and not args.course:
        p.error("--course-train needs --course")
    if args.course_episodes < 1:
        p.error("--course-episodes must be >= 1")
    if args.course:  # the course evaluation table (its own format: a column per controller)
        from . import course

        table.seconds_and_header(p, args)
        return course.main(args.course_policy or (), args.course_episodes, args.course_train,
                           args.course_minutes)
    register_all(args.train, args.train_ros, args.seeds, args.max_minutes)
    if args.list:
        print("\n".join(table.list_rows()))
        return 0
    seconds = table.seconds_and_header(p, args)
    graph = private_graph(args.no_ros)
    try:
        results = table.run(seconds, args.only)
    finally:
        if graph is not None:
            graph.stop()
    print(table.format_table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
