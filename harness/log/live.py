"""Serve a log live over the Foxglove WebSocket protocol while it is written (``--live``).

:class:`LiveServer` is a :class:`~railride.log.writer.LogTap`: given to the
:class:`~railride.log.writer.RideLogWriter` of a run, it advertises every topic of the log as its
channel is written (the log's ``ros2msg`` schema, CDR encoding and channel metadata) and
publishes every message as it is appended, in the same bytes, with the log time as the
message's log time. Topics added during the run (the comfort channels of a simulate log) are
advertised and published the same way.

Clock: Foxglove and Lichtblick stamp a live message with the time it arrives (its
``receiveTime``), not with the log time it carries, and plot it there: the wall clock, unless
the server advertises the ``time`` capability and broadcasts its own clock, whose latest value
then stamps what arrives. The tap advertises it and broadcasts the log time (the simulation
time, [ns]) before the messages of each row, so that every message is received at its own log
time. That needs the messages in log-time order across topics, and series computed from the
samples (the comfort channels, in 5 s blocks) are written behind them: the tap holds the
messages of subscribed channels back by ``delay_s`` of log time (:meth:`LiveServer.hold_back`,
set by the run to the most its series lag, :meth:`railride.comfort.annotate.LiveComfort.lag_s`)
and publishes, as each sample is written, the queued messages up to that much before it,
merged by log time. The live view thus runs ``delay_s`` behind the simulation. At the end of
the run the rest is published paced as before (a Ctrl-C: at once), the run's command returning
``delay_s`` / factor later. A message written later than the delay allows (none from railride's
own series) goes out at once, at the clock's time, and is counted in the record.

The server is foxglove-sdk's (``foxglove.start_server``, a Rust server on its own threads),
which speaks the protocol's current subprotocol ``foxglove.sdk.v1``.

Pacing: the tap lets a row of samples be written when its log time is due, ``(t - t_first) /
realtime_factor`` of wall time after the first one, and sleeps until then in the writer's
thread, which is the simulation's: a run with ``--realtime-factor 1`` takes as long as it
simulates. A set ``stop`` event (Ctrl-C) ends the pacing, so an interrupt is honoured after the
current step as without ``--live``.

Clients: one that connects late gets the run from then on; messages go out only on the
channels some client subscribed to (without a client the tap only paces and queues nothing).
Publishing never waits for a client: foxglove-sdk queues at most ``backlog`` messages per
client and, when the queue is full, drops that client's oldest message (other clients are not
affected); the time broadcasts go to a second queue of ``backlog`` frames per client, and a
client that lets that one fill (one that reads nothing for ``backlog`` rows of log time: 33 s
at 500 Hz) is disconnected by foxglove-sdk.
foxglove-sdk 0.30 neither reports these drops nor counts them where a caller can read them (it
logs "outbox for client ... full" at most every 30 s through the Rust log), so the
``railride.live`` record this tap adds at the end of the log gives, per client, the messages
offered to it (published on the topics it subscribed to, while subscribed) and says that the
drops are not reported.

Pitfalls of foxglove-sdk 0.30 met here: its ``stop`` waits for every client to take its close
frame, which one that reads nothing never does (:meth:`LiveServer.close` waits
:data:`CLOSE_WAIT_S` at most; the listening socket is closed at once); and it sends a
channel's advertisement to a connected client before it records the channel for that client
(``ConnectedClient::advertise_channels``), so a client that subscribes at once to a channel
created while it is connected (at the start of a run, or a series added during it) can be
answered with a status "Unknown channel ID"; subscribing again works. It sends a client's
time broadcasts and messages from two queues, taking from either at random when both hold
frames, so the order between a time and the messages that follow it is not kept (see
:meth:`LiveServer._step`): a client that falls behind by a few rows gets them stamped a few
rows early, until it catches up.
"""

from __future__ import annotations

import heapq
import ipaddress
import math
import threading
import time
from importlib.metadata import version
from typing import Sequence

import numpy as np

from railride.errors import UserError
from railride.log.writer import LogTopic, RideLogWriter

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
#: messages queued per client before its oldest is dropped [-]: about 4.7 s of a simulate log at
#: real time (500 Hz, 7 topics), so that a client's pause (a browser's garbage collection, a
#: busy machine) costs no data; foxglove-sdk's default, 1024, is 0.3 s of it
BACKLOG_MESSAGES = 16384
#: longest wait for clients to be disconnected at the end [s]
CLOSE_WAIT_S = 1.0
#: what the record says of drops (foxglove-sdk does not expose them)
DROPS_NOT_REPORTED = ("not reported by foxglove-sdk {version}: a client whose queue of "
                      "{backlog} messages is full loses its oldest queued message; offered "
                      "minus received is what a client lost")


def check_realtime_factor(value: float) -> float:
    """``--realtime-factor``: simulated seconds per wall second, > 0; ``inf`` for unpaced."""
    if not (value > 0 and not math.isnan(value)):
        raise UserError(f"--realtime-factor must be > 0 simulated seconds per wall second [s/s] "
                        f"(inf: unpaced); got {value:g}")
    return float(value)


def check_port(port: int) -> int:
    """``--live-port``: a TCP port 1-65535, or 0 for any free one."""
    if not 0 <= port <= 65535:
        raise UserError(f"--live-port must be a TCP port from 1 to 65535 (0: any free port) [-]; "
                        f"got {port}")
    return port


def is_loopback(host: str) -> bool:
    """Whether ``host`` only serves this machine (localhost, 127.0.0.0/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class _Clients:
    """foxglove-sdk's server listener: which client subscribed to which channel (called on the
    server's threads)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.subscribed: dict[int, set[int]] = {}  # client id -> channel ids, now
        self.seen: dict[int, int] = {}  # client id -> topics it ever subscribed to

    def on_subscribe(self, client, channel) -> None:
        with self.lock:
            channels = self.subscribed.setdefault(client.id, set())
            channels.add(channel.id)
            self.seen[client.id] = self.seen.get(client.id, 0) + 1

    def on_unsubscribe(self, client, channel) -> None:
        with self.lock:
            self.subscribed.get(client.id, set()).discard(channel.id)


class LiveServer:
    """A Foxglove WebSocket server that publishes a log as it is written, paced.

    Parameters
    ----------
    host, port
        Where to listen; port 0 picks a free port (:attr:`port` says which).
    realtime_factor
        Simulated seconds per wall second; ``math.inf`` publishes unpaced [s/s].
    stop
        An event (Ctrl-C's, :func:`railride.interrupts.stop_on_signals`) that ends the pacing.
    backlog
        Messages queued per client before its oldest is dropped [-].
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 realtime_factor: float = 1.0, *, stop: threading.Event | None = None,
                 backlog: int = BACKLOG_MESSAGES):
        self.host, self.requested_port = host, check_port(port)
        self.realtime_factor = check_realtime_factor(realtime_factor)
        self.backlog = int(backlog)
        self._stop = stop if stop is not None else threading.Event()
        self._clients = _Clients()
        self._server = None
        self._context = None
        self._channels: dict[str, object] = {}  # topic -> foxglove channel
        self._ids: dict[str, int] = {}  # topic -> channel id
        self._offered: dict[int, int] = {}  # client id -> messages offered to it
        self._origin: tuple[int, float] | None = None  # (log time [ns], wall time [s])
        self.delay_s, self._delay_ns = 0.0, 0  # log time published behind the samples
        # messages written, not yet published: [next log time [ns], sequence, entry], entry
        # [log times [ns], [(channel's log, payloads (rows, bytes) copied)], next row]
        self._queue: list[list] = []
        self._sequence = 0
        self._latest_ns = -1  # latest log time written [ns]
        self._paced_ns = -1  # latest log time waited for [ns]
        self._clock_ns = -1  # latest log time broadcast [ns]
        self.published = 0
        self.late = 0  # messages written after their time was published

    @property
    def port(self) -> int:
        """The port listened on."""
        return self._server.port if self._server is not None else self.requested_port

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def start(self) -> "LiveServer":
        """Listen; UserError naming host:port when it cannot (the port is in use)."""
        import foxglove

        self._context = foxglove.Context()
        try:
            self._server = foxglove.start_server(
                name="railride", host=self.host, port=self.requested_port,
                context=self._context, server_listener=self._clients,
                capabilities=[foxglove.Capability.Time], message_backlog_size=self.backlog)
        except RuntimeError as exc:
            reason = str(exc).removeprefix("FoxgloveError: ")
            raise UserError(f"--live cannot serve on {self.host}:{self.requested_port}: "
                            f"{reason}") from None
        return self

    def close(self) -> None:
        """Stop the server: the port is free again and clients are disconnected.

        foxglove-sdk's ``stop`` closes the listening socket at once but then waits for every
        client to take its close frame, behind its queue, which a client that reads nothing
        never does: it is waited for :data:`CLOSE_WAIT_S` at most, in a thread of its own, and
        such a connection is left to end with the process."""
        if self._server is not None:
            stopping = threading.Thread(target=self._server.stop, name="railride-live-stop",
                                        daemon=True)
            stopping.start()
            stopping.join(CLOSE_WAIT_S)
            self._server = None

    def __enter__(self) -> "LiveServer":
        return self.start()

    def __exit__(self, *exc_info) -> None:
        self.close()

    # -- the tap -----------------------------------------------------------------------------

    def add_topics(self, topics: Sequence[LogTopic]) -> None:
        import foxglove

        for topic in topics:
            schema = foxglove.Schema(name=topic.schema_name, encoding="ros2msg",
                                     data=topic.schema_text.encode())
            channel = foxglove.Channel(topic.name, schema=schema, message_encoding="cdr",
                                       context=self._context, metadata=topic.channel_metadata)
            self._channels[topic.name] = channel
            self._ids[topic.name] = channel.id()

    def hold_back(self, delay_s: float) -> None:
        """Publish ``delay_s`` of log time behind the samples written [s]: the most a series of
        the log is written behind them (set before the run's first message)."""
        if not (delay_s >= 0 and math.isfinite(delay_s)):
            raise ValueError(f"delay must be >= 0 and finite [s]; got {delay_s}")
        self.delay_s = float(delay_s)
        self._delay_ns = round(delay_s * 1e9)

    def append(self, topics: Sequence[LogTopic], times_ns: np.ndarray,
               payloads: Sequence[np.ndarray]) -> None:
        if self._server is None or not len(times_ns):
            return
        self._count_offered([self._ids[t.name] for t in topics], len(times_ns))
        # only the channels a client subscribed to: without one, pacing is all the tap does
        channels = [self._channels[t.name].base for t in topics]
        # copies: the writer's payload buffers are valid only during the call
        sinks = [(c.log, p.copy()) for c, p in zip(channels, payloads) if c.has_sinks()]
        times = times_ns.tolist()
        if self._origin is None:
            self._origin = (times[0], time.monotonic())
        if sinks:
            if times[0] < self._clock_ns:
                self.late += sum(t < self._clock_ns for t in times) * len(sinks)
            heapq.heappush(self._queue, [times[0], self._sequence, [times, sinks, 0]])
            self._sequence += 1
        if times[-1] <= self._latest_ns:  # a series behind the samples: what is due goes out
            self._publish_until(self._latest_ns - self._delay_ns)
        elif not self._queue:
            self._wait_until(times[-1])
            self._latest_ns = self._paced_ns = times[-1]
        else:  # samples: each row paced, and what is due behind it published
            for t in times:
                if t > self._latest_ns:
                    self._latest_ns = t
                    self._step(t, t - self._delay_ns)

    def _step(self, due_ns: int, horizon_ns: int) -> None:
        """Wait until the log time ``due_ns`` is due and publish the queue up to ``horizon_ns``.

        foxglove-sdk sends the time on a client's control queue and messages on its data queue,
        and takes from either at random when both hold frames: a time broadcast just before
        the messages of its row can go out after them, and stamp them with the row before. So
        the time of the next row due is broadcast halfway through the wait, apart from the
        messages of the rows before and after it (when paced)."""
        queue = self._queue
        if queue and self._clock_ns < queue[0][0] <= horizon_ns:
            self._wait_until((self._paced_ns + due_ns) // 2)
            self._server.broadcast_time(queue[0][0])
            self._clock_ns = queue[0][0]
        self._wait_until(due_ns)
        self._paced_ns = due_ns
        self._publish_until(horizon_ns)

    def _publish_until(self, horizon_ns: int) -> None:
        """Publish the queued messages with log times up to ``horizon_ns``, in log-time order,
        each row after a broadcast of its log time."""
        queue, server = self._queue, self._server
        while queue and queue[0][0] <= horizon_ns:
            head = heapq.heappop(queue)
            times, sinks, i = head[2]
            limit = min(horizon_ns, queue[0][0]) if queue else horizon_ns
            first = i
            while i < len(times) and times[i] <= limit:
                t = times[i]
                if t > self._clock_ns:
                    server.broadcast_time(t)
                    self._clock_ns = t
                for log, payload in sinks:
                    log(payload[i].tobytes(), t)
                i += 1
            self.published += (i - first) * len(sinks)
            if i < len(times):
                head[0], head[2][2] = times[i], i
                heapq.heappush(queue, head)

    def _drain(self) -> None:
        """Publish what is queued, paced as if the samples went on (a set ``stop``: at once)."""
        while self._queue and self._server is not None:
            t = self._queue[0][0]
            self._step(max(t + self._delay_ns, self._paced_ns), t)

    def _wait_until(self, log_time_ns: int) -> None:
        """Sleep until ``log_time_ns`` is due, unless unpaced or stopped."""
        if math.isfinite(self.realtime_factor) and not self._stop.is_set():
            first_ns, first_wall = self._origin
            due = first_wall + (log_time_ns - first_ns) * 1e-9 / self.realtime_factor
            delay = due - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)

    def _count_offered(self, channel_ids: list[int], rows: int) -> None:
        with self._clients.lock:
            for client, subscribed in self._clients.subscribed.items():
                n = sum(1 for c in channel_ids if c in subscribed)
                if n:
                    self._offered[client] = self._offered.get(client, 0) + n * rows

    def finish(self, log: RideLogWriter) -> None:
        self._drain()
        log.add_metadata("railride.live", self.record())

    def record(self) -> dict[str, str]:
        """The ``railride.live`` metadata: where it served, how paced, to whom, what."""
        with self._clients.lock:
            seen = dict(self._clients.seen)
        record = {
            "url": self.url, "host": self.host, "port": str(self.port),
            "realtime_factor": repr(self.realtime_factor),
            "delay_s": f"{self.delay_s:.9g}",
            "delay": ("the live view runs delay_s of log time behind the simulation, so that the "
                      "comfort channels, computed in 5 s blocks, arrive at their own times: the "
                      "server broadcasts the log time as its clock (the time capability) before "
                      "the messages of that time"),
            "backlog_messages": str(self.backlog),
            "messages_published": str(self.published),  # to at least one client
            "messages_late": str(self.late),  # written after their time was broadcast
            "clients": str(len(seen)),
            "dropped": DROPS_NOT_REPORTED.format(version=version("foxglove-sdk"),
                                                 backlog=self.backlog),
        }
        for client, topics in sorted(seen.items()):
            record[f"client.{client}.topics"] = str(topics)
            record[f"client.{client}.offered"] = str(self._offered.get(client, 0))
        return record
