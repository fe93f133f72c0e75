"""Arming and mode requests to mavros from a worker thread, so a setpoint loop never blocks.

Only the newest request of each kind waits; a state change drops the waiting ones
(:meth:`LatestRequests.invalidate`), so a stale mode never runs late. Used by the flight node and
the step test node; services: :mod:`gate_sim.ros.interface`.
"""
from __future__ import annotations

import threading

from gate_sim.ros import interface

#: Request kinds: ("arm", bool) and ("mode", PX4 custom mode); "set_mode" is the step test's name.
MODE_KINDS = ("mode", "set_mode")


def request_kind(kind):
    """The slot of a request kind: ``"mode"`` (also ``"set_mode"``) or ``"arm"``."""
    return "mode" if kind in MODE_KINDS else kind


class LatestRequests(object):
    """The waiting FCU requests, at most one per kind (the newest), without ROS.

    :meth:`take` hands out ``(kind, value, generation)``; :meth:`current` says, just before the
    service call, whether no :meth:`invalidate` came in between.
    """

    def __init__(self):
        self._cond = threading.Condition()
        self._pending = {}  # kind -> value, oldest kind first
        self.generation = 0

    def put(self, kind, value):
        """Wait to send ``(kind, value)``, replacing a waiting request of the same kind."""
        kind = request_kind(kind)
        with self._cond:
            self._pending.pop(kind, None)
            self._pending[kind] = value
            self._cond.notify()

    def invalidate(self):
        """Drop every waiting request (a state changed); returns the dropped ones."""
        with self._cond:
            dropped = list(self._pending.items())
            self._pending.clear()
            self.generation += 1
            return dropped

    def take(self, timeout=None):
        """The oldest waiting request as ``(kind, value, generation)``, or None after
        ``timeout`` s."""
        with self._cond:
            if not self._pending and not self._cond.wait_for(lambda: self._pending, timeout):
                return None
            kind = next(iter(self._pending))
            return kind, self._pending.pop(kind), self.generation

    def current(self, generation):
        """No :meth:`invalidate` since the request of ``generation`` was taken."""
        with self._cond:
            return generation == self.generation

    def __len__(self):
        with self._cond:
            return len(self._pending)


class FcuRequests(object):
    """:class:`LatestRequests` served by a daemon thread (create after ``rospy.init_node``).

    :param name: log prefix (the node's name).
    :param maxsize: unused (one request per kind waits); kept for callers.
    """

    def __init__(self, name, maxsize=16):
        import rospy

        self._rospy = rospy
        self.name = name
        self.pending = LatestRequests()
        self._stopping = False
        self._thread = threading.Thread(target=self._run, name="fcu_requests")
        self._thread.daemon = True
        self._thread.start()

    def put(self, kind, value):
        """Send ``(kind, value)`` soon (replacing a waiting one of its kind); never blocks."""
        self.pending.put(kind, value)

    def invalidate(self, why):
        """Drop the waiting requests because ``why`` (a state change); logs what was dropped."""
        dropped = self.pending.invalidate()
        if dropped:
            self._rospy.loginfo("%s: %s: dropped waiting FCU request(s) %s", self.name, why,
                                dropped)

    def stop(self):
        """End the worker (at its next poll)."""
        self._stopping = True

    def send_now(self, kind, value, timeout=1.0):
        """Send ``(kind, value)`` from the calling thread (the shutdown hook: the worker is
        stopping); returns whether the service answered."""
        self.stop()
        return self._send({}, request_kind(kind), value, timeout)

    def _send(self, proxies, kind, value, timeout=1.0, generation=None):
        """One service call (``proxies``: the cache); None when dropped, else whether it was
        answered."""
        rospy = self._rospy
        from mavros_msgs.srv import CommandBool, SetMode

        service, srv_type = {"arm": (interface.ARMING_SERVICE, CommandBool),
                             "mode": (interface.SET_MODE_SERVICE, SetMode)}[kind]
        try:
            if kind not in proxies:
                rospy.wait_for_service(service, timeout=timeout)
                proxies[kind] = rospy.ServiceProxy(service, srv_type)
            if generation is not None and not self.pending.current(generation):
                rospy.loginfo("%s: %s(%s) dropped: the state changed", self.name, service, value)
                return None
            if kind == "arm":
                resp = proxies[kind](value=bool(value))
                rospy.loginfo("%s: %s(%s) -> success=%s result=%d", self.name, service, value,
                              resp.success, resp.result)
            else:
                resp = proxies[kind](base_mode=0, custom_mode=str(value))
                rospy.loginfo("%s: %s(%s) -> mode_sent=%s", self.name, service, value,
                              resp.mode_sent)
            return True
        except (rospy.ROSException, rospy.ServiceException) as e:
            proxies.pop(kind, None)
            rospy.logwarn("%s: %s(%s) failed: %s", self.name, service, value, e)
            return False

    def _run(self):
        rospy = self._rospy
        proxies = {}
        while not rospy.is_shutdown() and not self._stopping:
            item = self.pending.take(timeout=0.2)
            if item is not None:
                kind, value, generation = item
                self._send(proxies, kind, value, generation=generation)
