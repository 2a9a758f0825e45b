"""The one UDP MAVLink endpoint (contract.endpoint) on real loopback sockets."""

import math
import time

from contract.dialect import parse_datagram, saturate, zagi
from contract.endpoint import MavEndpoint


def _pair():
    server = MavEndpoint(1, 1, peer_timeout=0.2, max_peers=2)
    client = MavEndpoint(255, 190, connect=server.address)
    return server, client


def _drain(ep, timeout=1.0):
    out = []
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end and not out:
        out = list(ep.receive(0.05))
    return out


def test_messages_go_both_ways_with_increasing_sequence_numbers():
    server, client = _pair()
    try:
        for _ in range(3):
            client.send(client.mav.heartbeat_encode(zagi.MAV_TYPE_GCS, 0, 0, 0, 0))
        got = []
        t_end = time.monotonic() + 1.0
        while len(got) < 3 and time.monotonic() < t_end:
            got += list(server.receive(0.05))
        assert [m.get_seq() for m, _ in got] == [0, 1, 2]          # mavlink.io: +1 per packet sent
        addr = got[0][1]
        assert addr in server.peers and server.destinations() == [addr]
        server.send(server.mav.heartbeat_encode(zagi.MAV_TYPE_FIXED_WING, 0, 0, 0, 0))   # to every peer
        back = _drain(client)
        assert back and back[0][0].get_srcSystem() == 1
    finally:
        server.close()
        client.close()


def test_bad_datagrams_and_foreign_sources_are_counted_not_yielded():
    server = MavEndpoint(1, 1, accept=(255, 190))
    client = MavEndpoint(255, 190, connect=server.address)
    stranger = MavEndpoint(42, 1, connect=server.address)
    try:
        client.send_bytes(b"\x00 not mavlink at all")
        good = client.pack(client.mav.heartbeat_encode(6, 8, 0, 0, 0))
        client.send_bytes(good[:-3] + bytes([good[-3] ^ 0xFF]) + good[-2:])        # CRC broken
        stranger.send(stranger.mav.heartbeat_encode(6, 8, 0, 0, 0))
        client.send(client.mav.heartbeat_encode(6, 8, 0, 0, 0))
        got = []
        t_end = time.monotonic() + 1.0
        while not got and time.monotonic() < t_end:
            got = list(server.receive(0.05))
        time.sleep(0.05)
        got += list(server.receive())
        assert [m.get_srcSystem() for m, _ in got] == [255]
        assert server.bad == 2 and server.foreign == 1
    finally:
        for e in (server, client, stranger):
            e.close()


def test_peers_expire_and_are_capped():
    server = MavEndpoint(1, 1, peer_timeout=0.2, max_peers=2)
    clients = [MavEndpoint(255, 190 + i, connect=server.address) for i in range(3)]
    try:
        for c in clients:
            c.send(c.mav.heartbeat_encode(6, 8, 0, 0, 0))
            time.sleep(0.02)
            list(server.receive(0.2))
        assert len(server.peers) == 2 and clients[0].address not in server.peers   # the oldest made room
        time.sleep(0.3)
        assert server.destinations() == []
    finally:
        server.close()
        for c in clients:
            c.close()


def test_a_field_its_wire_type_cannot_hold_is_clamped_not_raised():
    ep = MavEndpoint(1, 1)
    try:
        m = ep.mav.global_position_int_encode(2 ** 40, 10 ** 12, math.nan, -10 ** 12, 3.7, 1e9, -1e9, math.inf, 70000)
        data = ep.pack(m)
        (back,) = parse_datagram(ep.rx, data)
        assert (back.lat, back.lon, back.alt, back.vx, back.vy, back.vz, back.hdg) == (
            2 ** 31 - 1, 0, -2 ** 31, 32767, -32768, 32767, 65535)
        assert ep.saturated == 1
        m = ep.mav.estimator_status_encode(0, 0, math.inf, 1e300, math.nan, 0, 0, 0, 1e300, 0)
        (back,) = parse_datagram(ep.rx, ep.pack(m))
        assert back.vel_ratio == math.inf and back.pos_horiz_ratio > 3e38 and math.isnan(back.pos_vert_ratio)
        assert saturate(ep.mav.heartbeat_encode(1, 2, 3, 4, 5)) == []          # nothing to change
    finally:
        ep.close()


def test_the_gcs_link_serves_a_bounded_number_of_peers(instance):
    """1000 one-shot senders must not multiply the telemetry: the GCS link keeps at most MAX_PEERS
    besides its two static targets (it used to serve every one of 800 for 10 s each)."""
    from autopilot.server import MAX_PEERS, GcsLink
    link = GcsLink(instance)
    senders = [MavEndpoint(200 + i % 50, 190, connect=link.address) for i in range(100)]
    try:
        for _ in range(10):                      # 1000 datagrams from 100 sockets
            for s in senders:
                s.send(s.mav.heartbeat_encode(zagi.MAV_TYPE_GCS, 0, 0, 0, 0))
            list(link.receive(0.01))
        time.sleep(0.05)
        list(link.receive())
        assert len(link.peers) <= MAX_PEERS and len(link.destinations()) <= MAX_PEERS + 2
        # a ground station that keeps talking is not pushed out by a flood of one-shot senders
        gcs = MavEndpoint(255, 190, connect=link.address)
        senders.append(gcs)
        for _ in range(2):
            gcs.send(gcs.mav.heartbeat_encode(zagi.MAV_TYPE_GCS, 0, 0, 0, 0))
        time.sleep(0.05)
        list(link.receive())
        oneshot = [MavEndpoint(201, 190, connect=link.address) for _ in range(200)]
        senders += oneshot
        for s in oneshot:
            s.send(s.mav.heartbeat_encode(zagi.MAV_TYPE_GCS, 0, 0, 0, 0))
            list(link.receive())
        time.sleep(0.05)
        list(link.receive())
        assert gcs.address in link.destinations()
        assert not set(link.destinations()) & {s.address for s in oneshot}   # no streams for them
    finally:
        link.close()
        for s in senders:
            s.close()
