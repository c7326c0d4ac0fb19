"""Who gets a DDS writer's periodic HEARTBEAT while one of its readers lags (issue 18).

Runs inside a private network namespace (test_heartbeats.py starts it with `unshare -n`):

1. starts `formation launch SCENARIO --clock realtime` (five participants on domain 0);
2. once the run ticks, announces a *mute participant* over SPDP: a GUID, a unicast metatraffic
   locator on a UDP socket that never answers, and the built-in SEDP readers. Every node's
   discovery writers match its readers, which never acknowledge anything: they lag for good;
3. captures the loopback interface for a few seconds (an AF_PACKET socket, so root) and counts
   the HEARTBEAT submessages of the nodes' built-in discovery writers, by destination: the mute
   participant's port (by writer), or any other.

What the vendored RustDDS does (docs/upstream/rustdds-heartbeat-to-all.md,
rustdds-dcpstopic.md), and upstream RustDDS 0.15.1 does not:

* a writer's periodic HEARTBEAT goes to the readers that have not acknowledged everything
  (upstream: to every matched reader whenever one lags, so each participant that is up to date
  gets a copy of every HEARTBEAT meant for the mute one, and answers it);
* a writer that never wrote a sample sends no periodic HEARTBEAT (upstream: 10 a second to a
  reader that has not acknowledged; the participant-message writer is one);
* nothing is written on DCPSTopic (upstream: one sample per endpoint created), so that writer
  never wrote either and the mute participant's topic reader gets no HEARTBEAT;
* a participant announces itself every second while new participants appear (the mute one is
  new), rather than every 10 s (rustdds-spdp-startup.md). The capture counts each participant's
  SPDP announcements (distinct sequence numbers).

Writes a JSON result: heartbeats to the mute participant by writer, to the others, and what the
launcher did. Python standard library only.
"""

import argparse
import json
import os
import random
import socket
import struct
import subprocess
import time

ETH_P_ALL = 0x0003
PACKET_OUTGOING = 4
# The built-in discovery writers: SEDP publications, subscriptions, topics; participant message.
DISCOVERY_WRITERS = {0x000003C2, 0x000004C2, 0x000002C2, 0x000200C2}
# The SPDP writer (participant announcements).
SPDP_WRITER = 0x000100C2
SUB_HEARTBEAT, SUB_INFO_TS, SUB_DATA = 0x07, 0x09, 0x15


def parameter(pid, value):
    """One PL_CDR (little-endian) parameter, padded to 4 bytes."""
    value += b"\0" * (-len(value) % 4)
    return struct.pack("<HH", pid, len(value)) + value


def locator(port):
    """A UDPv4 locator of 127.0.0.1:port."""
    return struct.pack("<iI", 1, port) + b"\0" * 12 + bytes([127, 0, 0, 1])


def spdp_announcement(prefix, port, lease_s=30):
    """An RTPS datagram with one SPDP DATA: a participant that has the SEDP readers only."""
    detectors = (1 << 1) | (1 << 3) | (1 << 5) | (1 << 11) | (1 << 28)
    payload = b"".join([
        parameter(0x0015, bytes([2, 4])),               # PID_PROTOCOL_VERSION 2.4
        parameter(0x0016, bytes([0x01, 0x99])),         # PID_VENDORID (none registered)
        parameter(0x0050, prefix + bytes([0, 0, 1, 0xC1])),  # PID_PARTICIPANT_GUID
        parameter(0x0032, locator(port)),               # PID_METATRAFFIC_UNICAST_LOCATOR
        parameter(0x0031, locator(port)),               # PID_DEFAULT_UNICAST_LOCATOR
        parameter(0x0058, struct.pack("<I", detectors)),  # PID_BUILTIN_ENDPOINT_SET
        parameter(0x0002, struct.pack("<iI", lease_s, 0)),  # PID_PARTICIPANT_LEASE_DURATION
        struct.pack("<HH", 0x0001, 0),                  # PID_SENTINEL
    ])
    body = (struct.pack("<HH", 0, 16) + bytes([0, 1, 0, 0xC7]) + bytes([0, 1, 0, 0xC2])
            + struct.pack("<iI", 0, 1) + bytes([0, 3, 0, 0]) + payload)
    now = time.time()
    ts = struct.pack("<iI", int(now), int((now % 1) * 2**32))
    return (b"RTPS" + bytes([2, 4, 0x01, 0x99]) + prefix
            + struct.pack("<BBH", SUB_INFO_TS, 0x01, 8) + ts
            + struct.pack("<BBH", SUB_DATA, 0x05, len(body)) + body)


def submessages(datagram):
    """(heartbeats, announcements) of an RTPS datagram: the writer entity ids of its HEARTBEAT
    submessages, and the sequence numbers of its SPDP DATA (one per announcement, whatever the
    destination)."""
    if datagram[:4] != b"RTPS":
        return [], []
    beats, spdp, i = [], [], 20
    while i + 4 <= len(datagram):
        sid, flags = datagram[i], datagram[i + 1]
        end = "<" if flags & 1 else ">"
        (length,) = struct.unpack(end + "H", datagram[i + 2:i + 4])
        body = datagram[i + 4:i + 4 + length] if length else datagram[i + 4:]
        if sid == SUB_HEARTBEAT and len(body) >= 8:
            beats.append(struct.unpack(">I", body[4:8])[0])
        if sid == SUB_DATA and len(body) >= 20 and struct.unpack(">I", body[8:12])[0] == SPDP_WRITER:
            spdp.append(struct.unpack(end + "iI", body[12:20]))
        if length == 0:
            break
        i += 4 + length
    return beats, spdp


def capture(seconds, mute_port):
    """HEARTBEATs of the discovery writers seen on lo: to the mute port by writer entity id
    (hex), and to any other port in all; and the SPDP announcements by participant (GUID
    prefix, hex)."""
    s = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL))
    s.bind(("lo", 0))
    s.settimeout(0.2)
    to_mute, to_others = {f"{w:08x}": 0 for w in DISCOVERY_WRITERS}, 0
    announced = {}
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            frame, addr = s.recvfrom(65535)
        except socket.timeout:
            continue
        if addr[2] == PACKET_OUTGOING:  # lo shows every packet twice
            continue
        ip = frame[14:]
        if len(ip) < 28 or ip[9] != 17:
            continue
        ihl = (ip[0] & 15) * 4
        (dport,) = struct.unpack(">H", ip[ihl + 2:ihl + 4])
        rtps = ip[ihl + 8:]
        beats, spdp = submessages(rtps)
        if spdp:
            announced.setdefault(rtps[8:20].hex(), set()).update(spdp)
        for w in beats:
            if w not in DISCOVERY_WRITERS:
                continue
            if dport == mute_port:
                to_mute[f"{w:08x}"] += 1
            else:
                to_others += 1
    s.close()
    return to_mute, to_others, {p: len(sns) for p, sns in announced.items()}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repo", required=True)
    ap.add_argument("--scenario", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--result", required=True)
    ap.add_argument("--seconds", type=float, default=3.0)
    a = ap.parse_args()
    formation = os.path.join(a.repo, "target", "release", "formation")
    log = open(a.out + ".launcher.log", "w")
    launcher = subprocess.Popen(
        [formation, "launch", a.scenario, "--out", a.out, "--clock", "realtime", "--quiet"],
        stdout=log, stderr=subprocess.STDOUT)
    result = {"to_mute": None, "to_others": None}
    try:
        # The run ticks once the world's log says so; its endpoints are all announced by then.
        world_log = os.path.join(a.out, "logs", "world.log")
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and launcher.poll() is None:
            if os.path.exists(world_log) and "PROGRESS" in open(world_log).read():
                break
            time.sleep(0.1)
        time.sleep(1.0)  # the endpoints made after the handshake: announced and acknowledged
        mute = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        mute.bind(("127.0.0.1", 0))
        port = mute.getsockname()[1]
        prefix = bytes([0x01, 0x99]) + random.Random(18).randbytes(10)
        # Sent from the mute socket itself: RustDDS uses a loopback locator only for a peer whose
        # datagrams came from a loopback address.
        mute.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        for _ in range(3):
            mute.sendto(spdp_announcement(prefix, port), ("239.255.0.1", 7400))
            time.sleep(0.1)
        time.sleep(1.0)  # matched everywhere
        result["to_mute"], result["to_others"], result["spdp"] = capture(a.seconds, port)
        result["spdp"].pop(prefix.hex(), None)
        result["mute_port"] = port
    finally:
        result["launcher_exit"] = launcher.wait(timeout=120)
    with open(a.result, "w") as f:
        json.dump(result, f)


if __name__ == "__main__":
    main()
