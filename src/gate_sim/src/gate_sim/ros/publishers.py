"""Publishers for the flight path: never blocked by a subscriber that stops reading, and no
thread hand-off while subscribers keep up (issue 19, defect 1; docs/real_vehicle.md).

rospy's ``queue_size=None`` writes to every subscriber in the caller's thread and blocks once a
stalled reader's send buffer is full; ``queue_size=N`` hands every message to a send thread per
subscriber, which costs a thread wake-up on every message. :func:`publisher` does as roscpp
does: a message goes straight into the socket when the kernel takes all of it at once and
nothing is waiting before it, and otherwise joins that subscriber's queue (at most
``queue_size`` messages, the oldest whole one dropped), which the subscriber's own thread sends.
"""
from __future__ import annotations

import socket

try:  # rospy is only needed once a publisher is made (the core tests import this without it)
    from rospy.impl.tcpros_pubsub import QueuedConnection
except ImportError:  # pragma: no cover - no ROS on this machine
    QueuedConnection = object


class DirectFirstConnection(QueuedConnection):
    """One subscriber's connection (wraps rospy's TCPROS transport, as rospy's
    ``QueuedConnection`` does): :meth:`write_data` sends directly when the socket takes the
    whole message without blocking and neither the queue nor the send thread holds data; else
    it queues. A message the socket took in part has its rest sent first, never dropped."""

    def __init__(self, connection, queue_size):
        self._busy = False  # the send thread is writing what it took from the queue
        self._head_partial = False  # _queue[0] is the rest of a message partly sent
        self.direct = 0  # messages sent without the thread (tests, diagnostics)
        super(DirectFirstConnection, self).__init__(connection, queue_size)

    def write_data(self, data):
        conn = self._connection
        with self._lock:
            if self._error:
                error, self._error = self._error, None
                raise error
            if not self._queue and not self._busy and not conn.done and conn.socket:
                try:
                    n = conn.socket.send(data, socket.MSG_DONTWAIT)
                except BlockingIOError:
                    n = 0
                except OSError:
                    n = 0  # the send thread's write_data meets it again and closes
                if n == len(data):
                    conn.stat_bytes += n
                    conn.stat_num_msg += 1
                    self.direct += 1
                    return True
                if n:
                    conn.stat_bytes += n
                    data = data[n:]
                    self._head_partial = True
            elif self._queue_size > 0 and len(self._queue) >= self._queue_size:
                del self._queue[1 if self._head_partial else 0]
            self._queue.append(data)
            self._cond_data_available.notify()
        return True

    def _run(self):
        conn = self._connection
        while not conn.done:
            with self._lock:
                while not self._queue and not conn.done:
                    self._cond_data_available.wait()
                queue, self._queue = self._queue, []
                self._head_partial = False
                self._busy = bool(queue)
            for data in queue:
                try:
                    conn.write_data(data)  # blocking; only this subscriber's thread waits
                except Exception as e:
                    with self._lock:
                        self._error = e
            with self._lock:
                self._busy = False


def install(impl, queue_size):
    """Make the rospy publisher implementation ``impl`` (``Publisher.impl``) wrap each new
    subscriber's connection in a :class:`DirectFirstConnection` of ``queue_size`` (> 0)."""
    if getattr(impl, "_direct_first", None) is not None:
        return
    if not (isinstance(queue_size, int) and queue_size > 0):
        raise ValueError("queue_size must be an int > 0, got %r" % (queue_size,))
    impl.set_queue_size(None)  # rospy's own QueuedConnection off: this one instead
    add = impl.add_connection

    def add_connection(c):
        return add(DirectFirstConnection(c, queue_size))

    impl.add_connection = add_connection
    impl._direct_first = queue_size


def publisher(topic, data_class, queue_size, **kwargs):
    """``rospy.Publisher(topic, data_class, **kwargs)`` whose subscribers each get a
    :class:`DirectFirstConnection` of ``queue_size`` messages."""
    import rospy

    pub = rospy.Publisher(topic, data_class, queue_size=queue_size, **kwargs)
    install(pub.impl, queue_size)
    return pub
