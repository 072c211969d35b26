"""The live reference source (tele-operation): JSON lines in, the newest valid set-point out."""

from __future__ import annotations

import io
import math
import socket
import time

import pytest
from step_clock import StepClock

from twin.errors import InvalidInput
from twin.run.pacing import RealTimePacer
from twin.run.references import LiveReference, parse_live_source


def test_valid_lines_set_the_reference_and_bad_ones_are_counted():
    live = LiveReference(stale_s=1.0, clock=StepClock())
    assert live.reference_at(0.0) == (0.0, 0.0)
    assert live.feed_line('{"theta_deg": 40, "phi_deg": -30}\n')
    assert live.reference_at(0.0) == pytest.approx((math.radians(40), math.radians(-30)))
    for bad in (
        "not json",
        '{"theta_deg": 40}',
        '{"theta_deg": 120, "phi_deg": 0}',
        '{"theta_deg": 10, "phi_deg": 500}',
        '{"theta_deg": NaN, "phi_deg": 0}',
    ):
        assert not live.feed_line(bad)
    assert live.accepted == 1 and live.rejected == 5 and "theta_deg nan" in live.last_error
    assert live.reference_at(0.0) == pytest.approx((math.radians(40), math.radians(-30)))


def test_a_quiet_source_goes_stale_and_holds_the_last_set_point():
    clock = StepClock()
    live = LiveReference(stale_s=0.5, clock=clock)
    live.feed_line('{"theta_deg": 20, "phi_deg": 10}')
    clock.sleep(0.4)
    assert not live.stale()
    clock.sleep(0.2)
    assert live.stale() and live.reference_at(0.0)[0] == pytest.approx(math.radians(20))
    live.feed_line('{"theta_deg": 25, "phi_deg": 10}')
    assert not live.stale()


def test_set_points_over_a_loopback_socket_and_stdin():
    live = LiveReference()
    port = live.listen_tcp(0)
    with socket.create_connection(("127.0.0.1", port)) as conn:
        conn.sendall(b'{"theta_deg": 33, "phi_deg": 44}\n')
    t0 = time.monotonic()
    while live.accepted == 0 and time.monotonic() - t0 < 5:
        time.sleep(0.01)
    live.close()
    assert live.reference_at(0.0) == pytest.approx((math.radians(33), math.radians(44)))
    piped = LiveReference()
    piped.listen_stdin(io.StringIO('{"theta_deg": 5, "phi_deg": 6}\n'))
    t0 = time.monotonic()
    while piped.accepted == 0 and time.monotonic() - t0 < 5:
        time.sleep(0.01)
    assert piped.reference_at(0.0)[0] == pytest.approx(math.radians(5))


def test_live_source_specs():
    assert parse_live_source("tcp:5556") == ("tcp", 5556)
    assert parse_live_source("stdin") == ("stdin", 0)
    with pytest.raises(InvalidInput, match="tcp:PORT or stdin"):
        parse_live_source("udp:1")
    with pytest.raises(InvalidInput, match="loopback"):
        LiveReference().listen_tcp(0, host="0.0.0.0")


def test_the_pacer_keeps_absolute_deadlines_and_drops_missed_ticks():
    clock = StepClock()
    pacer = RealTimePacer(0.02, clock=clock, spin_s=0.0)
    for _ in range(5):
        clock.sleep(0.005)  # a loop body of 5 ms
        pacer.wait()
    assert clock.t == pytest.approx(0.10) and pacer.misses == 0  # no drift: 5 x 20 ms
    clock.sleep(0.065)  # an overrun of more than three periods
    pacer.wait()
    assert pacer.misses == 1 and pacer.skipped == 2  # the 0.14 and 0.16 s ticks
    before = clock.t
    pacer.wait()  # the next deadline is in the future: no burst of back-to-back periods
    assert clock.t > before and clock.t == pytest.approx(0.18)
    stats = pacer.summary()
    assert stats["deadline_misses"] == 1 and stats["skipped_periods"] == 2
    assert stats["loop_jitter_ms_max"] == pytest.approx(45.0)
