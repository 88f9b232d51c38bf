"""A Foxglove WebSocket client that keeps what a ``--live`` run serves it (tests/test_live.py,
tests/benchmarks/bench_live.py).

It speaks the protocol's JSON advertise/subscribe and binary Message Data and Time frames with
``websockets`` (foxglove-sdk has a server, no client).
"""

import json
import re
import struct
import threading
import time

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

#: the subprotocol foxglove-sdk 0.30 speaks (the same protocol as foxglove.websocket.v1)
SUBPROTOCOL = "foxglove.sdk.v1"


class LiveClient(threading.Thread):
    """Connects, subscribes to every channel as it is advertised and keeps what it receives:
    ``channels`` (id -> advertised channel), ``messages`` (topic -> [(log time, payload)]) and
    ``arrivals`` ([(topic, log time, the server's time last broadcast before it)]), the server's
    time being what Foxglove and Lichtblick stamp a live message with (its receiveTime);
    ``first_s`` and ``last_s``, when the first and the last message came (time.monotonic) [s]."""

    def __init__(self, url):
        super().__init__(daemon=True)
        # max_queue=None: the client's own reader never stops reading (no backpressure of ours)
        self.ws = connect(url, subprotocols=[SUBPROTOCOL], max_queue=None)
        self.channels, self.messages, self.arrivals = {}, {}, []
        self.server_time = None  # [ns]
        self.capabilities = []
        self.first = threading.Event()
        self.first_s = self.last_s = None
        self.start()

    def run(self):
        try:
            with self.ws:  # as a context manager, as websockets asks
                while True:
                    frame = self.ws.recv()
                    if isinstance(frame, str):
                        op = json.loads(frame)
                        if op["op"] == "serverInfo":
                            self.capabilities = op["capabilities"]
                        elif op["op"] == "advertise":
                            for channel in op["channels"]:
                                self.channels[channel["id"]] = channel
                                self.messages.setdefault(channel["topic"], [])
                            self.subscribe([c["id"] for c in op["channels"]])
                        elif op["op"] == "status" and (unknown := re.fullmatch(
                                r"Unknown channel ID: (\d+)", op["message"])):
                            # foxglove-sdk 0.30 can advertise a channel to a client that connects
                            # while it is created before it accepts subscriptions to it: ask again
                            self.subscribe([int(unknown.group(1))])
                    elif frame[0] == 0x01:  # Message Data: subscription id, log time, payload
                        subscription, log_time = struct.unpack_from("<IQ", frame, 1)
                        topic = self.channels[subscription]["topic"]
                        self.messages[topic].append((log_time, frame[13:]))
                        self.arrivals.append((topic, log_time, self.server_time))
                        self.last_s = time.monotonic()
                        self.first_s = self.first_s or self.last_s
                        self.first.set()
                    elif frame[0] == 0x02:  # Time: the server's clock [ns]
                        self.server_time, = struct.unpack_from("<Q", frame, 1)
        except ConnectionClosed:
            pass

    def subscribe(self, channel_ids):
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": c, "channelId": c} for c in channel_ids]}))
