"""`--live`: a run served over the Foxglove WebSocket protocol as it logs (railride.log.live).

A WebSocket client (``websockets``, speaking the protocol's JSON advertise/subscribe and binary
Message Data and Time frames) watches runs of the scripted stub FMU: it receives every topic's
messages in order, with the log's schemas, log times and payloads, in log-time order across
topics, the comfort channels included, and (but for the few that foxglove-sdk's two queues
reorder) each just after the server's clock broadcast of its log time, which the app stamps it
with; a client that never reads holds up neither the run nor the command's exit, and loses
messages; the log is the plain run's; the port is free again after the run and after SIGINT;
a port in use is one line and exit 2.
"""

import json
import re
import signal
import socket
import subprocess
import sys

import numpy as np
import pytest
from mcap.reader import make_reader
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from railride.cli import main
from railride.comfort.annotate import LIVE_BLOCK_S
from railride.fmi.stub import build_stub_fmu
from railride.log.live import LiveServer
from railride.log.reader import read_log
from railride.log.writer import RIDE_TOPICS, RideLogWriter, float64_topic

from live_client import SUBPROTOCOL, LiveClient


@pytest.fixture(scope="module")
def stub(tmp_path_factory):
    return build_stub_fmu(tmp_path_factory.mktemp("stub"), "scripted")


def slow_client(port, topics):
    """A client that subscribes to ``topics`` as they are advertised, then reads no more: the
    websockets connection stops reading its socket once it holds one message (max_queue=1)."""
    ws = connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], max_queue=1).__enter__()
    channels = set()
    while len(channels) < topics:
        op = json.loads(ws.recv(timeout=30))
        if op["op"] == "advertise":
            channels |= {c["id"] for c in op["channels"]}
    ws.send(json.dumps({"op": "subscribe", "subscriptions": [
        {"id": c, "channelId": c} for c in channels]}))
    return ws


def spawn(command, *argv):
    """``railride COMMAND ... --live --live-port 0`` in a child: (process, port)."""
    process = subprocess.Popen(
        [sys.executable, "-m", "railride", command, *map(str, argv), "--live",
         "--live-port", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = process.stderr.readline()
    match = re.search(r"serving the run live on ws://127\.0\.0\.1:(\d+) ", line)
    assert match, line + process.stderr.read()
    return process, int(match.group(1))


def finished(process):
    out, err = process.communicate(timeout=60)
    assert process.returncode == 0, err
    return err


def logged(path):
    """topic -> [(log time, payload)] and topic -> (channel, schema) of an MCAP file."""
    messages, channels = {}, {}
    with open(path, "rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            messages.setdefault(channel.topic, []).append((message.log_time, message.data))
            channels[channel.topic] = (channel, schema)
    return messages, channels


def test_client_receives_every_topic_in_order_as_logged(stub, tmp_path):
    out = tmp_path / "live.mcap"
    # 4 s at 2 x real time: 2 s of wall time, then the 8.1 s the live view runs behind in 4 s,
    # 3500 messages/s, which a Python client keeps up with
    process, port = spawn("simulate", "--fmu", stub, "--out", out, "--duration-s", 4,
                          "--realtime-factor", 2, "--quiet")
    client = LiveClient(f"ws://127.0.0.1:{port}")
    finished(process)
    client.join(timeout=30)
    messages, channels = logged(out)
    # every topic of the log, the comfort channels computed as the run goes among them (Wz
    # per 5 s record is advertised but has no message in 4 s); no other
    received_topics = {topic for topic, received in client.messages.items() if received}
    assert received_topics == set(messages) == {t.name for t in RIDE_TOPICS} | {
        f"/carbody/acceleration/{s}" for s in ("iso2631_rms_wb", "iso2631_rms_wk", "en12299_cc")}
    assert set(client.messages) - received_topics == {"/carbody/acceleration/wz_quality",
                                                      "/carbody/acceleration/wz_comfort"}
    for advertised in client.channels.values():
        if advertised["topic"] not in received_topics:
            continue  # no message in the log, where logged() finds its channel
        channel, schema = channels[advertised["topic"]]
        assert (advertised["encoding"], advertised["schemaEncoding"]) == ("cdr", "ros2msg")
        assert advertised["schemaName"] == schema.name
        assert advertised["schema"] == schema.data.decode()
        assert advertised["metadata"] == channel.metadata
    for topic in received_topics:
        # a client that connects late gets the run from then on: from its first message to
        # the last, every message of the log, in order, with its log time and bytes
        received = client.messages[topic]
        start = messages[topic].index(received[0])
        assert received == messages[topic][start:], topic
    first = client.messages["/carbody/acceleration"][0][0]
    assert first < 2e9  # it connected within the first half of the run (2 s of 4) [ns]


def test_messages_arrive_at_their_log_time_in_time_order_comfort_channels_included(stub, tmp_path):
    out = tmp_path / "clock.mcap"
    # 16 s at 100 Hz (three Wz records), 5 x real time: 3.2 s of wall time, then the delay
    # (the live view runs about 10 s of log time behind: a 5 s comfort block, the runner's
    # chunk of 2.56 s, the weighting's 0.64 s, half a Wz record) at the same pace
    process, port = spawn("simulate", "--fmu", stub, "--out", out, "--duration-s", 16,
                          "--sample-rate-hz", 100, "--realtime-factor", 5, "--quiet")
    client = LiveClient(f"ws://127.0.0.1:{port}")
    finished(process)
    client.join(timeout=30)
    assert "time" in client.capabilities
    messages, _ = logged(out)
    # every message of every topic, the comfort channels (Wz per 5 s record among them) too
    assert {t for t, received in client.messages.items() if received} == set(messages)
    assert "/carbody/acceleration/wz_quality" in messages
    for topic, received in client.messages.items():
        start = messages[topic].index(received[0])
        assert received == messages[topic][start:], topic
    # each message after a broadcast of its own log time, which the app stamps it with (its
    # receiveTime). Not always: foxglove-sdk sends the time and the messages on two queues
    # and takes from either at random, so a hiccup (of this machine, or of this client: a
    # backlog of messages behind a time broadcast) stamps a few rows early, as it does (e.g.
    # 184 of 11 656 messages here, by 10-70 ms). Most land on their own time, and none is
    # anywhere near the 5 s of the comfort blocks that came in bursts before
    errors = [log_time - clock for _, log_time, clock in client.arrivals]
    assert sum(e == 0 for e in errors) > len(errors) / 2
    assert max(abs(e) for e in errors) < LIVE_BLOCK_S / 2 * 1e9
    times = [log_time for _, log_time, _ in client.arrivals]
    assert times == sorted(times)  # in log-time order across topics
    live = read_log(out).metadata["railride.live"]
    assert float(live["delay_s"]) > 5.0  # at least a comfort block behind [s]
    assert live["messages_late"] == "0"


def test_slow_client_does_not_hold_up_the_run_and_loses_messages(stub, tmp_path):
    out = tmp_path / "slow.mcap"
    # 60 s at 500 Hz unpaced: 210 000 messages, far more than the client's queue (16384) and
    # the socket buffers between the server and a client that never reads (a few MB)
    process, port = spawn("simulate", "--fmu", stub, "--out", out, "--duration-s", 60,
                          "--realtime-factor", "inf", "--quiet")
    slow = slow_client(port, len(RIDE_TOPICS))
    finished(process)  # completes and exits although the slow client never reads
    live = read_log(out).metadata["railride.live"]
    published = int(live["messages_published"])  # while a client was subscribed
    offered = [int(v) for k, v in live.items() if k.endswith(".offered")]
    in_log = sum(len(rows) for rows in logged(out)[0].values())  # samples and comfort channels
    assert len(offered) == 1 and 0 < offered[0] <= published <= in_log
    frames = 0
    try:
        while True:  # what reached it, until the server's close
            frames += isinstance(slow.recv(timeout=10), bytes)
    except ConnectionClosed:
        pass
    assert 0 < frames < offered[0]  # it lost messages: dropped for it, the run went on


def test_live_log_equals_a_plain_runs(stub, tmp_path):
    argv = ["--fmu", stub, "--duration-s", 2, "--seed", 3, "--quiet"]
    plain = subprocess.run([sys.executable, "-m", "railride", "simulate", *map(str, argv),
                            "--out", tmp_path / "plain.mcap"], capture_output=True, text=True)
    assert plain.returncode == 0, plain.stderr
    process, _ = spawn("simulate", *argv, "--out", tmp_path / "live.mcap",
                       "--realtime-factor", 50)
    finished(process)
    (a, a_channels) = logged(tmp_path / "plain.mcap")
    (b, b_channels) = logged(tmp_path / "live.mcap")
    assert a == b
    assert {t: (c.message_encoding, c.metadata, s.name, s.encoding, s.data)
            for t, (c, s) in a_channels.items()} == \
        {t: (c.message_encoding, c.metadata, s.name, s.encoding, s.data)
         for t, (c, s) in b_channels.items()}
    plain_log, live_log = read_log(tmp_path / "plain.mcap"), read_log(tmp_path / "live.mcap")
    live_meta = dict(live_log.metadata)
    assert set(live_meta.pop("railride.live")) >= {"host", "port", "realtime_factor",
                                                   "messages_published", "clients", "dropped"}
    # what differs: the command line and the wall-clock start, and the file and command that
    # the comfort channels' record names, nothing else
    for meta in (plain_log.metadata, live_meta):
        meta["railride.run"] = {k: v for k, v in meta["railride.run"].items()
                                if k not in ("command", "started_utc")}
        meta["railride.ride_indices"] = {k: v for k, v in meta["railride.ride_indices"].items()
                                         if k not in ("source", "command")}
    assert plain_log.metadata == live_meta
    assert plain_log.attachments == live_log.attachments


def rebind(port):
    """Start a server on ``port``, as a second --live would; UserError if it is in use."""
    with LiveServer("127.0.0.1", port, 1.0):
        pass


def test_port_is_free_after_the_run_and_after_sigint(stub, tmp_path):
    process, port = spawn("simulate", "--fmu", stub, "--out", tmp_path / "a.mcap",
                          "--duration-s", 1, "--realtime-factor", 10)
    client = LiveClient(f"ws://127.0.0.1:{port}")
    finished(process)
    client.join(timeout=30)
    rebind(port)

    out = tmp_path / "b.mcap"
    process, port = spawn("simulate", "--fmu", stub, "--out", out, "--duration-s", 600)
    client = LiveClient(f"ws://127.0.0.1:{port}")
    assert client.first.wait(timeout=30)  # the run is under way and a client is connected
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=30)
    assert process.returncode == 130, err
    client.join(timeout=30)
    rebind(port)
    log = read_log(out)
    assert log.complete
    assert log.metadata["railride.stop"]["reason"] == "interrupted by SIGINT"
    assert log.metadata["railride.live"]["clients"] == "1"


def test_port_in_use_is_one_line_and_exit_2(stub, tmp_path, capsys):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        out = tmp_path / "never.mcap"
        code = main(["simulate", "--fmu", str(stub), "--out", str(out), "--duration-s", "1",
                     "--live", "--live-port", str(port)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and f"127.0.0.1:{port}" in err, err
    assert not out.exists()


@pytest.mark.parametrize("argv, message", [
    (["--live", "--realtime-factor", "0"], "--realtime-factor must be > 0 simulated seconds "
                                           "per wall second [s/s]"),
    (["--live", "--realtime-factor", "-2"], "--realtime-factor must be > 0"),
    (["--live", "--realtime-factor", "nan"], "--realtime-factor must be > 0"),
    (["--live", "--live-port", "70000"], "--live-port must be a TCP port from 1 to 65535"),
    (["--realtime-factor", "2"], "--realtime-factor only apply with --live"),
])
def test_bad_live_options_are_one_line_and_exit_2(stub, tmp_path, capsys, argv, message):
    out = tmp_path / "never.mcap"
    code = main(["simulate", "--fmu", str(stub), "--out", str(out), "--duration-s", "1", *argv])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and message in err, err
    assert not out.exists()


def test_a_host_beyond_loopback_is_warned_of(stub, tmp_path, capsys):
    code = main(["simulate", "--fmu", str(stub), "--out", str(tmp_path / "wide.mcap"),
                 "--duration-s", "0.1", "--quiet", "--live", "--live-host", "0.0.0.0",
                 "--live-port", "0", "--realtime-factor", "inf"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "warning: --live-host 0.0.0.0 serves the run to every machine" in err
    assert "unauthenticated" in err


class RecordingTap:
    def __init__(self):
        self.topics, self.messages, self.finished = [], [], 0

    def add_topics(self, topics):
        self.topics += [t.name for t in topics]

    def append(self, topics, times_ns, payloads):
        for i, t in enumerate(times_ns.tolist()):
            self.messages += [(topic.name, t, p[i].tobytes()) for topic, p in zip(topics, payloads)]

    def finish(self, log):
        self.finished += 1
        log.add_metadata("tap", {"messages": str(len(self.messages))})


def test_tap_sees_every_channel_and_message_the_log_gets(tmp_path):
    # samples and a series added after the start (as the comfort channels of a simulate log)
    tap = RecordingTap()
    path = tmp_path / "tapped.mcap"
    series = float64_topic("/comfort/wz", [("wz", "Sperling Wz", "1")])
    rng = np.random.default_rng(1)
    with RideLogWriter(path, 0.002, tap=tap) as log:
        log.write_samples(0, rng.standard_normal((10, 23)))
        log.add_series(series)
        log.write_samples(10, rng.standard_normal((5, 23)))
        log.write_series(series.name, np.array([5_000_000, 25_000_000]), np.array([1.5, 2.5]))
    assert tap.topics == [t.name for t in RIDE_TOPICS] + [series.name]
    assert tap.finished == 1
    messages, _ = logged(path)
    in_log = sorted((topic, t, bytes(data)) for topic, rows in messages.items()
                    for t, data in rows)
    assert sorted(tap.messages) == in_log
    assert read_log(path).metadata["tap"] == {"messages": str(len(in_log))}


def test_cosim_live_serves_every_component_topic_as_logged(built_fmu, skyhook_fmu, tmp_path):
    ssp = tmp_path / "skyhook.ssp"
    assert main(["build-ssp", "--out", str(ssp), "--fmu", str(built_fmu), "--skyhook-fmu",
                 str(skyhook_fmu), "--skyhook-gain-ns-m", "20000", "--seed", "3"]) == 0
    out = tmp_path / "active.mcap"
    # 2 s at 2 ms and 4 x real time: 0.5 s of wall time
    process, port = spawn("cosim", ssp, "--out", out, "--duration-s", 2, "--realtime-factor", 4,
                          "--quiet")
    client = LiveClient(f"ws://127.0.0.1:{port}")
    finished(process)
    client.join(timeout=30)
    messages, _ = logged(out)
    # Wz per 5 s record is advertised but has no message in 2 s
    received_topics = {topic for topic, received in client.messages.items() if received}
    assert received_topics == set(messages) > {t.name for t in RIDE_TOPICS} | {
        "/carbody/acceleration/en12299_cc"}
    for topic in received_topics:
        received = client.messages[topic]
        assert received == messages[topic][messages[topic].index(received[0]):], topic
