#!/usr/bin/env python3
"""Probe of the realtime gate_sim's Ctrl-C race (run by flight_faults_check.py with a master up).

rospy closes every topic in a pre-shutdown hook while ``rospy.is_shutdown()`` is still False, so a
timer callback that fires then published to a closed topic and printed a traceback. This probe
starts the node in-process, registers a pre-shutdown hook *after* rospy's (hooks run in order),
fires the node's timer callback and state check from it, i.e. exactly in that window, and exits 0;
a traceback on stderr (``signal_shutdown`` prints the hook's exception) is the failure.
"""
import sys
import time

import rospy

from gate_sim.ros import interface, realtime_node, sim_params


def main():
    rospy.init_node("gate_sim_shutdown_probe", disable_signals=True)
    params = sim_params.read_params({"mode": "realtime", "body": "probe"}.get)
    node = realtime_node.RealtimeNode(params).start()
    fired = []

    def in_the_window(reason):
        node._on_timer(None)
        node.check_state_change(time.monotonic() + 10.0)
        fired.append(reason)

    rospy.core.add_preshutdown_hook(in_the_window)
    time.sleep(1.0)
    rospy.signal_shutdown("probe")
    print("probe: hook fired %d time(s) (%s)" % (len(fired), interface.SIM_NODE_NAME))
    return 0 if fired else 1


if __name__ == "__main__":
    sys.exit(main())
