"""Time-of-flight ranging between an unknown node and the reference nodes (Steps 2-3).

An unknown node broadcasts ``{ID, T_s, (a, b, c)}``; reference node ``i`` stamps the arrival
``T_r`` with its own clock and turns the time of flight into a range
``L_i = c (T_r - T_s)``. The simulated measurement is

    L_i = d_i + b - c * delta + n_i + e_i,   n_i ~ N(0, sigma_i^2),
    e_i = E_i * [U_i < p_nlos],  E_i ~ Exp(mean = nlos_mean),

with ``d_i`` the true distance, ``b`` a constant bias, ``delta`` the unknown node's clock
offset relative to the (synchronised) reference clocks, ``e_i`` a positive
non-line-of-sight excess, and the packet lost (range NaN, ``received`` False) with
probability ``p_drop``. All randomness comes from an explicit ``numpy.random.Generator``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import LocalizationError

__all__ = [
    "SPEED_OF_LIGHT",
    "BroadcastPacket",
    "RangeBatch",
    "RangeReading",
    "RangingModel",
    "ReferenceNode",
    "range_from_tof",
    "receive_broadcast",
    "simulate_ranges",
]

#: Propagation speed of the radio signal [m/s].
SPEED_OF_LIGHT = 299_792_458.0


@dataclass(frozen=True)
class ReferenceNode:
    """A WSN reference node at a known position.

    Attributes
    ----------
    id : int
        Node identifier.
    position : tuple of float, [m]
        2 or 3 coordinates.
    sigma : float, [m]
        Standard deviation of this node's range noise.
    """

    id: int
    position: tuple[float, ...]
    sigma: float = 0.1

    def __post_init__(self) -> None:
        pos = tuple(float(v) for v in self.position)
        object.__setattr__(self, "position", pos)
        if len(pos) not in (2, 3) or not all(np.isfinite(pos)):
            raise LocalizationError(
                f"reference node {self.id}: position must be 2 or 3 finite numbers"
            )
        if not (np.isfinite(self.sigma) and self.sigma > 0):
            raise LocalizationError(f"reference node {self.id}: sigma must be > 0")


@dataclass(frozen=True)
class BroadcastPacket:
    """The localization packet ``{ID, T_s, (a, b, c)}`` sent by an unknown node.

    Attributes
    ----------
    node_id : int
        ID of the unknown node.
    t_send : float, [s]
        ``T_s``, send time read on the unknown node's clock.
    position : tuple of float, [m]
        ``(a, b, c)``: the coordinates the node reports (its latest estimate); not used
        for ranging.
    """

    node_id: int
    t_send: float
    position: tuple[float, ...] = ()


@dataclass(frozen=True)
class RangingModel:
    """Error model of time-of-flight ranging.

    Attributes
    ----------
    bias : float, [m]
        Constant range bias ``b`` added to every range.
    clock_offset : float, [s]
        ``delta``: unknown-node clock minus reference clocks; the range changes by
        ``-speed * delta`` (1 ns is about 0.3 m).
    nlos_prob : float, [-]
        Probability ``p_nlos`` that a range is non-line-of-sight.
    nlos_mean : float, [m]
        Mean of the exponential positive excess of an NLOS range.
    drop_prob : float, [-]
        Probability ``p_drop`` that a packet is lost (range NaN).
    speed : float, [m/s]
        Propagation speed ``c``.
    """

    bias: float = 0.0
    clock_offset: float = 0.0
    nlos_prob: float = 0.0
    nlos_mean: float = 1.0
    drop_prob: float = 0.0
    speed: float = SPEED_OF_LIGHT

    def __post_init__(self) -> None:
        for name in ("bias", "clock_offset", "nlos_mean", "speed"):
            if not np.isfinite(getattr(self, name)):
                raise LocalizationError(f"ranging model: {name} must be finite")
        for name in ("nlos_prob", "drop_prob"):
            v = getattr(self, name)
            if not (0.0 <= v <= 1.0):
                raise LocalizationError(f"ranging model: {name} must be in [0, 1], got {v}")
        if self.nlos_mean < 0:
            raise LocalizationError("ranging model: nlos_mean must be >= 0")
        if self.speed <= 0:
            raise LocalizationError("ranging model: speed must be > 0")


@dataclass(frozen=True)
class RangeReading:
    """What one reference node makes of one broadcast packet.

    Attributes
    ----------
    reference_id : int
        ID of the receiving reference node.
    unknown_id : int
        ``ID`` field of the packet.
    t_send : float, [s]
        ``T_s`` from the packet.
    t_receive : float, [s]
        ``T_r`` on the reference node's clock; NaN if the packet was lost.
    range : float, [m]
        ``L_i = c (T_r - T_s)``; NaN if the packet was lost.
    received : bool
    nlos : bool
        Whether the simulated path was non-line-of-sight (ground truth, for analysis).
    """

    reference_id: int
    unknown_id: int
    t_send: float
    t_receive: float
    range: float
    received: bool
    nlos: bool


@dataclass(frozen=True)
class RangeBatch:
    """Simulated ranges from ``n`` unknown-node positions to ``m`` reference nodes.

    Attributes
    ----------
    ranges : (n, m) ndarray, [m]
        Measured ranges; NaN where the packet was dropped.
    received : (n, m) ndarray of bool
    nlos : (n, m) ndarray of bool
        Ground-truth NLOS flags.
    """

    ranges: np.ndarray
    received: np.ndarray
    nlos: np.ndarray


def range_from_tof(t_send: float, t_receive: float, speed: float = SPEED_OF_LIGHT) -> float:
    """Range from a time of flight, ``L = c (T_r - T_s)``.

    Parameters
    ----------
    t_send, t_receive : float, [s]
    speed : float, [m/s]

    Returns
    -------
    float, [m]
    """
    return float(speed * (t_receive - t_send))


def _check_rng(rng: object) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise TypeError("rng must be a numpy.random.Generator (e.g. numpy.random.default_rng(0))")
    return rng


def simulate_ranges(
    positions: np.ndarray,
    anchors: np.ndarray,
    sigma: float | np.ndarray,
    model: RangingModel,
    rng: np.random.Generator,
) -> RangeBatch:
    """Draw noisy ranges from unknown-node positions to reference nodes.

    Parameters
    ----------
    positions : (n, dim) or (dim,) array_like, [m]
        True unknown-node positions.
    anchors : (m, dim) array_like, [m]
        Reference-node positions.
    sigma : float or (m,) array_like, [m]
        Noise standard deviation per reference node.
    model : RangingModel
    rng : numpy.random.Generator

    Returns
    -------
    RangeBatch
        Arrays of shape (n, m) ((1, m) for a single position).
    """
    rng = _check_rng(rng)
    x = np.atleast_2d(np.asarray(positions, dtype=float))
    a = np.asarray(anchors, dtype=float)
    if a.ndim != 2 or x.shape[1] != a.shape[1]:
        raise LocalizationError(
            f"positions {x.shape} and reference nodes {a.shape} differ in dimension"
        )
    s = np.broadcast_to(np.asarray(sigma, dtype=float), (a.shape[0],))
    if not np.all(np.isfinite(s) & (s >= 0)):
        raise LocalizationError("sigma must be finite and >= 0")
    n, m = x.shape[0], a.shape[0]
    d = np.linalg.norm(x[:, None, :] - a[None, :, :], axis=-1)
    noise = rng.standard_normal((n, m)) * s
    nlos = rng.random((n, m)) < model.nlos_prob
    excess = np.where(nlos, rng.exponential(1.0, (n, m)) * model.nlos_mean, 0.0)
    dropped = rng.random((n, m)) < model.drop_prob
    # L_i = d_i + b - c delta + n_i + e_i
    r = d + model.bias - model.speed * model.clock_offset + noise + excess
    r[dropped] = np.nan
    return RangeBatch(ranges=r, received=~dropped, nlos=nlos)


def receive_broadcast(
    packet: BroadcastPacket,
    true_position: Sequence[float],
    nodes: Sequence[ReferenceNode],
    model: RangingModel,
    rng: np.random.Generator,
) -> tuple[RangeReading, ...]:
    """Steps 2-3: every reference node receives ``packet`` and computes its range.

    The packet leaves at true time ``T_s - delta`` (the unknown node's clock is ``delta``
    ahead) and arrives at ``T_r = T_s - delta + (L_i + c delta) / c`` on the reference
    clock, so ``c (T_r - T_s)`` equals the simulated range of :func:`simulate_ranges`
    (same random draws for the same generator state).

    Parameters
    ----------
    packet : BroadcastPacket
    true_position : (dim,) sequence of float, [m]
        Where the unknown node really is.
    nodes : sequence of ReferenceNode
    model : RangingModel
    rng : numpy.random.Generator

    Returns
    -------
    tuple of RangeReading
        One per node, in the order of ``nodes``.
    """
    if not nodes:
        raise LocalizationError("no reference nodes")
    anchors = np.array([nd.position for nd in nodes], dtype=float)
    sig = np.array([nd.sigma for nd in nodes])
    batch = simulate_ranges(true_position, anchors, sig, model, rng)
    out = []
    for i, nd in enumerate(nodes):
        rng_i = float(batch.ranges[0, i])
        ok = bool(batch.received[0, i])
        t_r = packet.t_send + rng_i / model.speed if ok else float("nan")
        out.append(
            RangeReading(
                reference_id=nd.id,
                unknown_id=packet.node_id,
                t_send=packet.t_send,
                t_receive=t_r,
                range=range_from_tof(packet.t_send, t_r, model.speed) if ok else float("nan"),
                received=ok,
                nlos=bool(batch.nlos[0, i]),
            )
        )
    return tuple(out)
