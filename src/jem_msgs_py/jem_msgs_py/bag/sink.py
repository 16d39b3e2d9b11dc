"""The recorder's writing side: a queue, a writer thread and the log-time rule.

The ROS callbacks only append ``(topic, cdr_bytes, receive_ns)`` to a queue;
one thread takes them off, gives each its log time and writes it
(:class:`.writer.BagWriter`, which closes a chunk at least every
``flush_period_s``). The executor thread never waits on compression or disk.

Log time (``time_source``):

- ``"header"`` (sim time, the default): a message whose type starts with a
  ``std_msgs/Header`` or a ``builtin_interfaces/Time`` (``rosgraph_msgs/Clock``)
  is logged at that stamp, read straight from the CDR bytes (offset 4:
  ``int32 sec``, ``uint32 nanosec`` after the 4-byte encapsulation header).
  Only topics that ``use_stamp`` accepts count as stamped: ``/diagnostics``
  is stamped by each node's own clock (wall time in a sim run), so by default
  it is not. A topic paired with a stamped one in ``stamp_pairs`` (the
  controller's ``status`` with its ``ee_pose``: both are published once per
  answered state) takes the stamp of the partner message with the same index,
  exact whatever order the recorder takes them in. Any other unstamped message
  (``std_msgs/String`` mode, diagnostics) takes the newest stamp received
  before it on a stamped topic of the same namespace (a controller's mode
  change follows its own outputs of that step), else the newest of all; one
  that arrives before any stamped message waits and takes the first stamp.
  In a lockstep run this is the sim time of the step (the plant stamps state
  k with t_k, the controller answers with the same stamp), independent of
  wall-clock jitter.
- ``"receive"``: the wall-clock time rmw received the sample, as ``ros2 bag
  record`` without ``--use-sim-time``; the publish time is then the
  publisher's source timestamp (rosbag2's ``send_timestamp``).

With ``"header"`` the publish time is written equal to the log time.

File order = log-time order (``mcap doctor --strict-message-order``): the recorder
takes each topic's samples in turn, so the log times above arrive out of order
(joint_states k+1 before effort_command k). A reorder buffer (a heap by log time,
then arrival) holds each message until the newest log time is ``reorder_window_ns``
past it, and writes what is released in log-time order; ``close`` writes the rest.
Why not log time = receive order, as rosbag2 does: then a lockstep bag's log times
would be wall-clock and no longer the steps' sim time, which the bag tools, the
figures and the offline runner's bags (log time = stamp) share. A message older than
what was already written (later than the window) is logged at the last written
time instead and counted in ``late``.

``derive(topic, data)``: extra messages written at the same log time right after a
message (the recorder's ``/tf`` from ``joint_states``), counted in ``derived``.
"""

from __future__ import annotations

import heapq
import queue
import struct
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from jem_msgs_py.bag import schemas
from jem_msgs_py.bag.writer import BagWriter

_STOP = object()
PAIR_LIMIT = 10_000  # [messages] held for a partner stamp before giving up on the pairing
_STAMP = struct.Struct("<iI")
_STAMP_BE = struct.Struct(">iI")
_STAMP_TYPES = (
    "std_msgs/Header",
    "std_msgs/msg/Header",
    "builtin_interfaces/Time",
    "builtin_interfaces/msg/Time",
)


def _parent(topic: str) -> str:
    """Namespace of a topic: ``/jem/controller/mode`` -> ``/jem/controller``."""
    return topic.rsplit("/", 1)[0]


def is_stamped_type(msg_type: str) -> bool:
    """Whether the first field of ``msg_type`` is a Header or a Time (its stamp leads the CDR)."""
    try:
        text = schemas.msg_text(msg_type)
    except schemas.SchemaError:
        return False
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        if "=" in line:
            continue  # a constant, not a field
        first_type = line.split()[0]
        return first_type in _STAMP_TYPES or (
            "/" not in first_type
            and f"{schemas.split_type(msg_type)[0]}/{first_type}" in _STAMP_TYPES
        )
    return False


def cdr_stamp_ns(data: bytes) -> int | None:
    """The leading ``builtin_interfaces/Time`` of a CDR message, in ns (None if malformed)."""
    if len(data) < 12:
        return None
    little = data[1] & 1  # encapsulation kind: 0x0001 CDR_LE, 0x0000 CDR_BE
    sec, nanosec = (_STAMP if little else _STAMP_BE).unpack_from(data, 4)
    if sec < 0 or nanosec >= 1_000_000_000:
        return None
    return sec * 1_000_000_000 + nanosec


@dataclass(frozen=True)
class TopicDecl:
    topic: str
    msg_type: str
    offers: list[dict[str, Any]]
    type_hash: str


class RecordingSink:
    """Queue + writer thread around a :class:`BagWriter` (see the module docstring)."""

    def __init__(
        self,
        writer: BagWriter,
        time_source: str = "header",
        use_stamp: Callable[[str], bool] | None = None,
        stamp_pairs: Mapping[str, str] | None = None,
        reorder_window_ns: int = 500_000_000,
        derive: Callable[[str, bytes], list[tuple[str, bytes]]] | None = None,
    ) -> None:
        if time_source not in ("header", "receive"):
            raise ValueError(f"time_source {time_source!r} is not 'header' or 'receive'")
        self.writer = writer
        self.time_source = time_source
        self._use_stamp = use_stamp or (lambda _topic: True)
        # unstamped topic -> stamped topic published once with it per step
        self._pair_source = dict(stamp_pairs or {})
        self._pair_of_source = {src: dst for dst, src in self._pair_source.items()}
        self._spare_stamps: dict[str, deque[int]] = {s: deque() for s in self._pair_of_source}
        self._pair_wait: dict[str, deque[tuple[bytes, int]]] = {
            d: deque() for d in self._pair_source
        }
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._stamped: dict[str, bool] = {}
        self._latest_stamp: int | None = None
        self._latest_by_parent: dict[str, int] = {}
        self._waiting: list[tuple[str, bytes, int, int | None]] = []  # unstamped, before any stamp
        self.error: str | None = None
        self._window_ns = int(reorder_window_ns)
        self._derive = derive
        self._heap: list[tuple[int, int, str, bytes, int | None]] = []
        self._seq = 0
        self._newest = -(2**62)  # newest log time given to the buffer
        self._released = -(2**62)  # log time of the last message written
        self.late = 0  # messages logged at the last written time (arrived past the window)
        self.derived = 0
        self.written = 0
        self.max_backlog = 0
        self._thread = threading.Thread(target=self._run, name="bag-writer", daemon=True)
        self._thread.start()

    # -- called from the executor thread (cheap) ----------------------------------------------

    def declare(self, topic: str, msg_type: str, offers: list[dict[str, Any]], type_hash: str):
        self._queue.put(TopicDecl(topic, msg_type, offers, type_hash))

    def put(self, topic: str, data: bytes, receive_ns: int, source_ns: int | None = None) -> None:
        """Queue one sample; ``receive_ns``/``source_ns``: rmw's wall-clock times [ns]."""
        self._queue.put((topic, data, receive_ns, source_ns))

    def backlog(self) -> int:
        return self._queue.qsize()

    def close(self, timeout: float = 30.0) -> None:
        """Write everything queued, finish the bag (summary, metadata.yaml)."""
        self._queue.put(_STOP)
        self._thread.join(timeout)
        if self._thread.is_alive():
            self.error = self.error or "writer thread did not finish in time"
        if self.error is None:
            self.writer.close()

    # -- writer thread ------------------------------------------------------------------------

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is _STOP:
                break
            if self.error is not None:
                continue  # keep draining so producers never block; the error is reported
            try:
                if isinstance(item, TopicDecl):
                    self.writer.add_topic(
                        item.topic, item.msg_type, item.offers, type_hash=item.type_hash or None
                    )
                    self._stamped[item.topic] = self._use_stamp(item.topic) and is_stamped_type(
                        item.msg_type
                    )
                else:
                    self._write(*item)
            except Exception as exc:  # the node reports it and stops
                self.error = f"{type(exc).__name__}: {exc}"
            backlog = self._queue.qsize()
            if backlog > self.max_backlog:
                self.max_backlog = backlog
        try:
            for topic, waiting in self._pair_wait.items():  # partners that never came
                for data, receive_ns in waiting:
                    self._emit(topic, data, self._latest_stamp or receive_ns)
                    self.written += 1
                waiting.clear()
            for topic, data, receive_ns, _ in self._waiting:  # no stamp ever came
                self._emit(topic, data, receive_ns)
                self.written += 1
            self._waiting.clear()
            self._release(final=True)
        except Exception as exc:
            self.error = f"{type(exc).__name__}: {exc}"

    def _emit(self, topic: str, data: bytes, log_ns: int, publish_ns: int | None = None) -> None:
        """Into the reorder buffer (with what ``derive`` makes of it), then write what is due."""
        heap = self._heap
        self._seq += 1
        heapq.heappush(heap, (log_ns, self._seq, topic, data, publish_ns))
        if self._derive is not None:
            for extra_topic, extra in self._derive(topic, data):
                self._seq += 1
                heapq.heappush(heap, (log_ns, self._seq, extra_topic, extra, None))
                self.derived += 1
        if log_ns > self._newest:
            self._newest = log_ns
        self._release()

    def _release(self, final: bool = False) -> None:
        heap, limit = self._heap, self._newest - self._window_ns
        while heap and (final or heap[0][0] <= limit):
            log_ns, _, topic, data, publish_ns = heapq.heappop(heap)
            if log_ns < self._released:
                self.late += 1
                log_ns = self._released
            self._released = log_ns
            self.writer.write(topic, data, log_ns, publish_ns)

    def _write(self, topic: str, data: bytes, receive_ns: int, source_ns: int | None) -> None:
        if self.time_source == "receive":
            self._emit(topic, data, receive_ns, source_ns)
            self.written += 1
            return
        stamp = cdr_stamp_ns(data) if self._stamped.get(topic, False) else None
        if stamp is not None:
            if self._latest_stamp is None and self._waiting:
                for w_topic, w_data, _, _ in self._waiting:
                    self._emit(w_topic, w_data, stamp)
                    self.written += 1
                self._waiting.clear()
            if self._latest_stamp is None or stamp > self._latest_stamp:
                self._latest_stamp = stamp
            parent = _parent(topic)
            if stamp > self._latest_by_parent.get(parent, -1):
                self._latest_by_parent[parent] = stamp
            self._emit(topic, data, stamp)
            partner = self._pair_of_source.get(topic)
            if partner is not None:
                waiting = self._pair_wait[partner]
                if waiting:
                    self._emit(partner, waiting.popleft()[0], stamp)
                    self.written += 1
                else:
                    self._spare_stamps[topic].append(stamp)
        elif topic in self._pair_source:
            spare = self._spare_stamps[self._pair_source[topic]]
            if spare:
                self._emit(topic, data, spare.popleft())
            elif len(self._pair_wait[topic]) < PAIR_LIMIT:
                self._pair_wait[topic].append((data, receive_ns))
                return
            else:  # the partner stream stopped: do not hold messages forever
                self._emit(topic, data, self._latest_stamp or receive_ns)
        elif self._latest_stamp is not None:
            # The newest stamp of the same node's stamped topics (same namespace), else
            # the newest of all: a controller's mode change follows its own outputs.
            stamp = self._latest_by_parent.get(_parent(topic), self._latest_stamp)
            self._emit(topic, data, stamp)
        else:
            self._waiting.append((topic, data, receive_ns, source_ns))
            return
        self.written += 1


def now_ns() -> int:
    return time.time_ns()
