"""Tests of twin.io.protocol: life cycle, zero outputs on exit, write checks, Sample."""

from __future__ import annotations

import numpy as np
import pytest

import twin.io
from twin.errors import InvalidInput
from twin.io.protocol import BaseBackend, IOBackend, IOStateError, RecordingBackend, Sample
from twin.io.safety import SafetyGuard
from twin.measurement import TipMeasurement


def test_all_names_in_dunder_all_import():
    for name in twin.io.__all__:
        assert hasattr(twin.io, name), name


def test_recording_backend_satisfies_the_protocol():
    assert isinstance(RecordingBackend(), IOBackend)


def test_context_manager_configures_activates_and_zeroes_on_exit():
    io = RecordingBackend()
    with io:
        assert io.state == "active"
        io.write([0.5, 0.0, 0.2, 0.0])
    assert io.state == "created"  # closed: zero written, deactivated, released
    assert io.calls == ["configure", "activate", "write", "write", "deactivate", "close"]
    np.testing.assert_array_equal(io.writes[-1], np.zeros(4))
    np.testing.assert_array_equal(io.last_duty, np.zeros(4))


def test_outputs_are_zeroed_even_when_the_loop_raises():
    io = RecordingBackend()
    with pytest.raises(ZeroDivisionError), io:
        io.write([0.9, 0.0, 0.0, 0.9])
        _ = 1 / 0
    np.testing.assert_array_equal(io.writes[-1], np.zeros(4))
    assert io.calls[-2:] == ["deactivate", "close"]


def test_write_refuses_unsafe_duty_instead_of_clipping():
    with RecordingBackend() as io:
        for bad in ([1.2, 0, 0, 0], [np.nan, 0, 0, 0], [0.1, 0.2]):
            with pytest.raises(InvalidInput, match="duty"):
                io.write(bad)
        assert len(io.writes) == 0


def test_life_cycle_order_is_enforced():
    io = RecordingBackend()
    with pytest.raises(IOStateError, match="before configure"):
        io.read()
    io.configure()
    with pytest.raises(IOStateError, match="activate"):
        io.write(np.zeros(4))
    io.read()  # readable once configured, no actuation
    with pytest.raises(IOStateError, match="configure"):
        io.configure()
    io.deactivate()  # no-op when not active: nothing written
    assert io.writes == []


def test_scripted_samples_and_callable_samples():
    samples = [Sample(t_s=0.0), Sample(t_s=0.02, temperatures_k=np.full(4, 300.0))]
    with RecordingBackend(samples) as io:
        assert io.read().t_s == 0.0
        assert io.read().temperatures_k is not None
        assert io.read().t_s == 0.02  # the last one repeats

    def echo(k, last_duty):
        return Sample(t_s=k * 0.1, temperatures_k=300.0 + 78.0 * last_duty)

    with RecordingBackend(echo) as io:
        io.write([1.0, 0.0, 0.0, 0.0])
        s = io.read()
        assert s.temperatures_k is not None and s.temperatures_k[0] == pytest.approx(378.0)


def test_sample_validates_shapes_and_time():
    with pytest.raises(InvalidInput, match="temperatures_k"):
        Sample(t_s=0.0, temperatures_k=np.zeros(3))
    with pytest.raises(InvalidInput, match="t_s"):
        Sample(t_s=float("nan"))
    tip = TipMeasurement(t_s=0.0, valid=True, tip_m=(0.0, 0.0, 0.13))
    assert Sample(t_s=0.0, tip=tip).tip is tip


class FailingDeactivate(BaseBackend):
    """A backend whose zero write raises: deactivate must still run and leave the state safe."""

    def __init__(self):
        super().__init__()
        self.deactivated = False

    def _configure(self):
        pass

    def _write(self, duty):
        if not duty.any():
            raise OSError("device gone")

    def _read(self):
        return Sample(t_s=0.0)

    def _deactivate(self):
        self.deactivated = True


def test_deactivate_hook_runs_even_if_the_zero_write_fails():
    io = FailingDeactivate()
    with pytest.raises(OSError), io:
        io.write([0.5, 0.0, 0.0, 0.0])
    assert io.deactivated and io.state == "created"


def test_guarded_loop_never_sends_unsafe_duty_to_the_backend():
    guard = SafetyGuard()
    with RecordingBackend() as io:
        for k, req in enumerate([[0.3, 0.4, 0, 0], [np.nan, 0, 2.0, 0], [-1, 0, 0, 0.5]]):
            duty, _ = guard.apply(req, k * 0.02, np.full(4, 300.0))
            io.write(duty)
    w = np.array(io.writes)
    assert np.all((w >= 0) & (w <= 1)) and np.all(w[:, 0] * w[:, 1] == 0)
