"""Ranging model: statistics of noise, bias, clock offset, NLOS and drops; packets."""

import dataclasses

import numpy as np
import pytest

from flocking.localization import (
    SPEED_OF_LIGHT,
    BroadcastPacket,
    LocalizationError,
    RangingModel,
    ReferenceNode,
    box_layout,
    range_from_tof,
    receive_broadcast,
    simulate_ranges,
)

A = box_layout().anchors
X = np.array([2.0, 3.0, 1.0])
D = np.linalg.norm(A - X, axis=1)
N = 20000


def _draw(model, sigma=0.1, seed=0, n=N):
    return simulate_ranges(np.tile(X, (n, 1)), A, sigma, model, np.random.default_rng(seed))


def test_noiseless_ranges_are_distances():
    b = simulate_ranges(X, A, 0.0, RangingModel(), np.random.default_rng(0))
    assert b.ranges.shape == (1, 8)
    np.testing.assert_allclose(b.ranges[0], D, rtol=0, atol=1e-12)


def test_gaussian_noise_per_node_and_bias():
    sig = np.linspace(0.05, 0.4, 8)
    b = _draw(RangingModel(bias=0.3), sigma=sig)
    err = b.ranges - D
    np.testing.assert_allclose(err.mean(axis=0), 0.3, atol=5 * sig.max() / np.sqrt(N))
    np.testing.assert_allclose(err.std(axis=0), sig, rtol=0.03)


def test_clock_offset_shifts_range_by_minus_c_delta():
    b = simulate_ranges(X, A, 0.0, RangingModel(clock_offset=1e-9), np.random.default_rng(0))
    np.testing.assert_allclose(b.ranges[0] - D, -SPEED_OF_LIGHT * 1e-9, atol=1e-9)
    assert abs(SPEED_OF_LIGHT * 1e-9 - 0.2998) < 1e-4


def test_nlos_probability_and_positive_excess():
    b = _draw(RangingModel(nlos_prob=0.2, nlos_mean=1.5), sigma=0.0)
    frac = b.nlos.mean()
    se = np.sqrt(0.2 * 0.8 / b.nlos.size)
    assert abs(frac - 0.2) < 5 * se
    excess = (b.ranges - D)[b.nlos]
    assert np.all(excess > 0)
    assert excess.mean() == pytest.approx(1.5, rel=0.03)
    np.testing.assert_allclose((b.ranges - D)[~b.nlos], 0.0, atol=1e-12)


def test_drop_rate_and_nan_mask():
    b = _draw(RangingModel(drop_prob=0.3))
    dropped = ~b.received
    se = np.sqrt(0.3 * 0.7 / dropped.size)
    assert abs(dropped.mean() - 0.3) < 5 * se
    np.testing.assert_array_equal(np.isnan(b.ranges), dropped)


def test_seeded_through_explicit_generator():
    m = RangingModel(nlos_prob=0.1, drop_prob=0.1)
    b1, b2 = _draw(m, seed=5, n=10), _draw(m, seed=5, n=10)
    np.testing.assert_array_equal(b1.ranges, b2.ranges)
    assert not np.array_equal(_draw(m, seed=6, n=10).ranges, b1.ranges, equal_nan=True)
    for bad in (0, None, np.random.RandomState(0)):
        with pytest.raises(TypeError, match="Generator"):
            simulate_ranges(X, A, 0.1, m, bad)


def test_broadcast_packet_time_of_flight():
    nodes = [ReferenceNode(id=10 + i, position=tuple(p), sigma=0.1) for i, p in enumerate(A)]
    pkt = BroadcastPacket(node_id=7, t_send=12.5, position=(0.0, 0.0, 0.0))
    model = RangingModel(bias=0.05, clock_offset=2e-9, drop_prob=0.25)
    readings = receive_broadcast(pkt, X, nodes, model, np.random.default_rng(9))
    batch = simulate_ranges(X, A, 0.1, model, np.random.default_rng(9))
    assert [rd.reference_id for rd in readings] == list(range(10, 18))
    for rd, r, ok in zip(readings, batch.ranges[0], batch.received[0], strict=True):
        assert rd.unknown_id == 7 and rd.t_send == 12.5 and rd.received == ok
        if ok:
            assert rd.range == pytest.approx(r, abs=1e-6)
            assert range_from_tof(rd.t_send, rd.t_receive) == pytest.approx(rd.range, abs=1e-6)
            assert rd.t_receive > rd.t_send
        else:
            assert np.isnan(rd.range) and np.isnan(rd.t_receive)
    assert not all(rd.received for rd in readings)


def test_data_types_are_frozen_and_validated():
    node = ReferenceNode(id=1, position=(0, 0, 3))
    with pytest.raises(dataclasses.FrozenInstanceError):
        node.sigma = 1.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        RangingModel().bias = 1.0  # type: ignore[misc]
    with pytest.raises(LocalizationError, match="sigma"):
        ReferenceNode(id=2, position=(0, 0), sigma=0.0)
    with pytest.raises(LocalizationError, match="position"):
        ReferenceNode(id=2, position=(0, 0, 0, 0))
    with pytest.raises(LocalizationError, match="nlos_prob"):
        RangingModel(nlos_prob=1.5)
    with pytest.raises(LocalizationError, match="drop_prob"):
        RangingModel(drop_prob=-0.1)
    assert range_from_tof(0.0, 1e-8) == pytest.approx(2.99792458)
