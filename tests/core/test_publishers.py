"""gate_sim.ros.publishers.DirectFirstConnection on a real socket pair (no ROS master): direct
sends while the reader keeps up, never a blocked writer when it stops, whole messages only and in
order once it reads again (issue 19, defect 1)."""
import socket
import struct
import threading
import time

import pytest
from workspace import require

require("rospy")

from gate_sim.ros.publishers import DirectFirstConnection, install  # noqa: E402


class FakeTransport:
    """What DirectFirstConnection uses of rospy's TCPROSTransport (blocking sendall write)."""

    def __init__(self, sock):
        self.socket, self.done = sock, False
        self.stat_bytes = self.stat_num_msg = 0
        self.endpoint_id = "fake"

    def set_cleanup_callback(self, cb):
        self.cleanup = cb

    def write_data(self, data):
        self.socket.sendall(data)
        self.stat_bytes += len(data)
        self.stat_num_msg += 1

    def close(self):
        self.done = True
        self.cleanup(self)


def frame(i, size):
    """A TCPROS-like message: 4-byte length, then ``i`` and padding."""
    body = struct.pack("<I", i) + b"x" * (size - 4)
    return struct.pack("<I", len(body)) + body


def parse(stream):
    """The message numbers in ``stream``; asserts it is whole frames, none cut."""
    out, k = [], 0
    while k < len(stream):
        (n,) = struct.unpack_from("<I", stream, k)
        assert k + 4 + n <= len(stream), "a frame cut at byte %d" % k
        out.append(struct.unpack_from("<I", stream, k + 4)[0])
        k += 4 + n
    return out


@pytest.fixture
def pair():
    a, b = socket.socketpair()
    a.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
    b.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    yield a, b
    a.close()
    b.close()


def read_all(sock, timeout=1.0):
    sock.settimeout(timeout)
    chunks = []
    try:
        while True:
            c = sock.recv(65536)
            if not c:
                break
            chunks.append(c)
    except socket.timeout:
        pass
    return b"".join(chunks)


def test_a_reader_that_keeps_up_gets_every_message_without_the_thread(pair):
    a, b = pair
    t = FakeTransport(a)
    c = DirectFirstConnection(t, 5)
    got = []
    for i in range(200):
        c.write_data(frame(i, 120))
        got.append(b.recv(65536))
    assert c.direct == 200
    assert parse(b"".join(got)) == list(range(200))
    assert t.stat_num_msg == 200
    t.close()


def test_a_stalled_reader_never_blocks_the_writer_and_loses_only_whole_messages(pair):
    a, b = pair
    t = FakeTransport(a)
    c = DirectFirstConnection(t, 5)
    n, worst = 400, 0.0
    for i in range(n):  # ~ 400 * 700 B: far beyond the socket buffers; the reader is asleep
        t0 = time.perf_counter()
        c.write_data(frame(i, 700))
        worst = max(worst, time.perf_counter() - t0)
    assert worst < 0.05, "write_data blocked %.3f s on a stalled reader" % worst
    assert c.direct < n  # the buffers filled: the rest went through the queue
    assert len(c._queue) <= 5 + 1  # at most queue_size (+ the rest of a message cut in part)
    stream = read_all(b)
    ids = parse(stream)
    assert ids == sorted(ids) and len(set(ids)) == len(ids)  # in order, none twice
    assert ids[-1] == n - 1  # the newest arrives; old ones were dropped whole
    assert len(ids) < n
    t.close()


def test_order_holds_across_direct_and_queued_sends(pair):
    a, b = pair
    t = FakeTransport(a)
    c = DirectFirstConnection(t, 0)  # unbounded queue: nothing may be lost
    received = []
    reader = threading.Thread(target=lambda: received.append(read_all(b, 2.0)))
    for i in range(300):
        c.write_data(frame(i, 900))
        if i == 150:
            reader.start()  # the reader wakes up late: queued and direct sends mix
    reader.join()
    assert parse(received[0]) == list(range(300))
    t.close()


def test_install_needs_a_positive_queue_size():
    class Impl:
        def set_queue_size(self, q):
            self.q = q

        def add_connection(self, c):
            return c

    with pytest.raises(ValueError, match="queue_size"):
        install(Impl(), 0)
    impl = Impl()
    install(impl, 3)
    assert impl.q is None  # rospy's own wrapping is off
