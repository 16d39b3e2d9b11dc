"""``jem_replay BAG``: plays a bag back onto its topics with the recorded timing.

Each message is published (as its stored CDR bytes, not re-encoded) when
``(log_time - t_first) / rate`` has elapsed on the wall clock since the
start, ``t_first`` being the bag's first log time plus ``start_offset_s``.
Publishers use each channel's recorded QoS (reliability, durability, depth;
an unknown recorded depth becomes 1000, one second of a 1 kHz stream).

``/clock``: a bag that holds ``/clock`` (a lockstep run) replays it as
recorded; otherwise, with ``publish_clock``, the replay publishes the bag's
log time on ``/clock`` at ``clock_frequency_hz``. A controller started with
``use_sim_time`` then runs open loop against a recorded plant stream:
``topics: [/jem/joint_states, /jem/motor_states, /clock]``.

Exit codes: 0 done (or SIGINT/SIGTERM), 1 the bag is unreadable (one line
on stderr), 2 bad parameters.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterator, Sequence
from typing import Any

from jem_msgs_py import stop
from jem_msgs_py import topics as wire
from jem_msgs_py.bag import metadata as md
from jem_msgs_py.bag import schemas
from jem_msgs_py.bag.errors import BagError
from jem_msgs_py.bag.reader import BagReader, verify
from jem_msgs_py.bag.select import TopicSelector
from jem_msgs_py.cli_errors import one_line
from jem_msgs_py.params import ParamError, ParamSpec, declare_parameters, node_main

PROG = "jem_replay"
ACK_TIMEOUT_S = 5.0  # [s] at the end, wait this long at most for reliable acknowledgements
UNKNOWN_DEPTH = 1000  # [messages] publisher history when the recording has none
_DERIVED = frozenset({wire.TF, wire.TF_STATIC})  # tf2_msgs: replayed only where installed

SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("bag", "string", "", "bag folder or .mcap file (the BAG argument overrides it)"),
    ParamSpec("rate", "double", 1.0, "playback speed factor", range=(1e-3, 1e3)),
    ParamSpec(
        "topics",
        "string_array",
        ["/**"],
        "topics to replay: names or patterns ('*' one name token, '**' any number)",
    ),
    ParamSpec("exclude_regex", "string", "", "topics never replayed (empty: none)"),
    ParamSpec(
        "start_offset_s",
        "double",
        0.0,
        "skip this much of the bag's start [s of log time]",
        range=(0.0, 1e9),
    ),
    ParamSpec("loop", "bool", False, "start over at the end until stopped"),
    ParamSpec(
        "publish_clock",
        "bool",
        True,
        "publish the bag's time on /clock when the bag has no /clock of its own",
    ),
    ParamSpec(
        "clock_frequency_hz",
        "double",
        100.0,
        "rate of the synthesised /clock [Hz]",
        range=(1.0, 10000.0),
    ),
    ParamSpec(
        "check_bag",
        "bool",
        True,
        "verify every chunk (CRC) before publishing anything, so a damaged bag is refused "
        "instead of played in part",
    ),
    ParamSpec(
        "wait_for_subscribers_s",
        "double",
        0.0,
        "before playing, wait up to this long until every replayed topic has a subscriber [s]",
        range=(0.0, 3600.0),
    ),
)

DESCRIPTION = "Play a bag back onto its topics with the recorded timing (rate, filter, loop)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag_arg", metavar="BAG", nargs="?", help="bag folder or .mcap file")


def publisher_qos(info: md.TopicInfo) -> Any:
    """QoS to offer for a recorded topic (its first recorded offer; see the module doc)."""
    from rclpy.qos import QoSProfile

    if not info.offered_qos_profiles:
        return QoSProfile(depth=UNKNOWN_DEPTH)
    offer = dict(info.offered_qos_profiles[0])
    if not offer.get("depth"):
        offer["depth"] = UNKNOWN_DEPTH
    if offer.get("history") not in ("keep_last", "keep_all"):
        offer["history"] = "keep_last"
    return md.qos_from_dict(offer)


def schedule(start_ns: int, first_log_ns: int, log_ns: int, rate: float) -> float:
    """Wall-clock due time [s, monotonic] of a message logged at ``log_ns``."""
    return start_ns / 1e9 + (log_ns - first_log_ns) / 1e9 / rate


class Player:
    """Publishes one pass of the bag; the node's logic without the argument handling."""

    def __init__(self, node: Any, reader: BagReader, params: dict[str, Any]) -> None:
        self.node = node
        self.reader = reader
        self.rate = params["rate"]
        try:
            selector = TopicSelector(params["topics"], params["exclude_regex"])
        except ValueError as exc:
            raise ParamError(f"parameter 'topics'/'exclude_regex': {exc}") from None
        infos = reader.topics()
        self.topics = [t for t in infos if selector.wants(t)]
        if not self.topics:
            raise ParamError(
                f"parameter 'topics': none of the bag's topics match ({', '.join(infos)})"
            )
        self.publishers = {}
        for name in list(self.topics):
            try:
                cls = schemas.message_class(infos[name].type)
            except schemas.SchemaError as exc:
                if name not in _DERIVED:
                    raise BagError(f"{reader.mcap_path}: topic {name}: {exc}") from None
                # /tf of a bag is tf2_msgs, which has no Python package here: jem_view
                # derives the transforms from the replayed joint states instead.
                node.get_logger().warning(f"{name}: {exc}; not replayed")
                self.topics.remove(name)
                continue
            self.publishers[name] = node.create_publisher(cls, name, publisher_qos(infos[name]))
        self.first_log_ns = reader.start_ns + round(params["start_offset_s"] * 1e9)
        self.clock_pub = None
        if params["publish_clock"] and wire.CLOCK not in self.topics:
            from rosgraph_msgs.msg import Clock

            from jem_msgs_py.qos import CLOCK_QOS

            self.clock_pub = node.create_publisher(Clock, wire.CLOCK, CLOCK_QOS)
            self.clock_period_ns = round(1e9 / params["clock_frequency_hz"])
        self.published = 0

    def wait_for_subscribers(self, timeout_s: float, ok: Any) -> None:
        deadline = time.monotonic() + timeout_s
        while ok() and time.monotonic() < deadline:
            if all(p.get_subscription_count() > 0 for p in self.publishers.values()):
                time.sleep(0.2)  # matched: give reliable readers a moment to complete matching
                return
            time.sleep(0.02)

    def wait_for_acks(self, timeout_s: float) -> None:
        """Let reliable subscribers acknowledge the tail before the publishers go away."""
        from rclpy.duration import Duration

        deadline = time.monotonic() + timeout_s
        for pub in [*self.publishers.values(), self.clock_pub]:
            if pub is not None:
                left = max(0.0, deadline - time.monotonic())
                pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))

    def _messages(self) -> Iterator[tuple[str, bytes, int]]:
        for topic, _, data, log_ns in self.reader.messages(self.topics, start_ns=self.first_log_ns):
            yield topic, data, log_ns

    def play_once(self, ok: Any) -> bool:
        """One pass; False when stopped early (``ok()`` turned false)."""
        t0 = time.monotonic_ns()
        next_clock_ns = self.first_log_ns
        for topic, data, log_ns in self._messages():
            due = schedule(t0, self.first_log_ns, log_ns, self.rate)
            while True:
                if self.clock_pub is not None and next_clock_ns <= log_ns:
                    clock_due = schedule(t0, self.first_log_ns, next_clock_ns, self.rate)
                    if clock_due <= due:
                        if not self._sleep_until(clock_due, ok):
                            return False
                        self._publish_clock(next_clock_ns)
                        next_clock_ns += self.clock_period_ns
                        continue
                break
            if not self._sleep_until(due, ok):
                return False
            self.publishers[topic].publish(data)
            self.published += 1
        return True

    def _publish_clock(self, ns: int) -> None:
        from rosgraph_msgs.msg import Clock

        from jem_msgs_py.convert import ns_to_stamp

        self.clock_pub.publish(Clock(clock=ns_to_stamp(ns)))

    @staticmethod
    def _sleep_until(due_s: float, ok: Any) -> bool:
        while True:
            if not ok():
                return False
            delay = due_s - time.monotonic()
            if delay <= 0:
                return True
            time.sleep(min(delay, 0.05))  # stay responsive to SIGINT


def run(options: argparse.Namespace | None, _argv: list[str]) -> int:
    import rclpy

    node = rclpy.create_node(wire.REPLAY_NODE)
    params = declare_parameters(node, SPECS)
    bag = (options.bag_arg if options is not None else None) or params["bag"]
    if not bag:
        raise ParamError("no bag given (BAG argument or parameter 'bag')")
    try:
        reader = BagReader(bag)
        problem = verify(reader.mcap_path) if params["check_bag"] else None
        if problem is not None:
            reader.close()
            raise BagError(f"{reader.mcap_path}: corrupt bag ({problem}); nothing played")
        with reader:
            player = Player(node, reader, params)
            player.wait_for_subscribers(params["wait_for_subscribers_s"], stop.running)
            node.get_logger().info(
                f"replaying {len(player.topics)} topics of {reader.mcap_path} "
                f"at rate {player.rate:g}"
            )
            while stop.running():
                if not player.play_once(stop.running) or not params["loop"]:
                    break
            player.wait_for_acks(ACK_TIMEOUT_S)
    except BagError as exc:  # 2: no bag at that path; 1: damaged or unreadable
        print(f"{PROG}: {one_line(exc)}", file=sys.stderr)
        return exc.exit_code
    finally:
        node.destroy_node()
    print(f"{PROG}: published {player.published} messages", file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return node_main(wire.REPLAY_NODE, SPECS, DESCRIPTION, run, argv, add_arguments=add_arguments)


if __name__ == "__main__":
    sys.exit(main())
