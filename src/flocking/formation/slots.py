"""Formation slot tables of the FMOA paper (Sec. 5.3) and their placement in the world.

Formation frame
---------------
``x`` to the right, ``y`` forward (the front vehicle is at ``+y``), ``z`` up, in metres. The
origin is the paper's: the midpoint of the second layer in ``x, y``; heights are measured from
the reference level ``centre[2]`` of :func:`place`. Slot ``i`` of every table is the paper's
destination ``(x_{i+1}, y_{i+1})``; slot 0 is the front vehicle (layer 1), slots 1-2 layer 2
(left, right), slots 3-5 layer 3 (left, middle, right). :data:`SLOT_LAYERS` holds that labelling.

Tables (``t = tan(beta)``, slots ``(x, y)`` [m], front first)
--------------------------------------------------------------
``paper``
    (0, L), (-Lt, 0), (Lt, 0), (-2Lt, -L), (0, -L), (2Lt, -L); all at height H0.
``paper-literal``
    (0, L), (-Lt, 0), (Lt, 0), (-2Lt, 0), (0, -L), (2Lt, 0); all at height H0.
``layers``
    (0, L1) at H0; (-L2/2, 0), (L2/2, 0) at H0 - H; (-L2, -L1), (0, -L1), (L2, -L1) at H0 - 2H.

``paper`` is the corrected table and the default. As printed, slots 4 and 6 sit at ``y = 0``,
putting four of the six slots on one line between the front and the rear vehicle; with
``y = -L`` instead the table is three rows of 1, 2, 3 and, for ``beta = 30 deg``, an exact
triangular lattice whose nearest neighbours are all ``2 L tan(beta) = L / cos(beta)`` apart
(``tan^2 b + 1 = 4 tan^2 b`` iff ``tan b = 1/sqrt(3)``). The printed table stays selectable as
``paper-literal``.

``layers`` (the paper's different-height formation) is this project's reading: the paper
names the inputs ``H0, H, L1, L2`` and the layer sizes 1, 2, 3 but gives no ``x, y`` formula
(its Fig. 9/10 are not in the text). Here ``L1`` is the spacing between consecutive layers
along the heading and ``L2`` the spacing between neighbours within a layer; layer ``k``
(``k = 0, 1, 2``) flies at ``H0 - k H``. With ``L1 = L``, ``L2 = 2 L tan(beta)`` and ``H = 0`` it
is the ``paper`` table.

Other vehicle counts: ``paper`` and ``layers`` are rows of ``1, 2, ..., m`` vehicles: row ``k``
(``k = 0..m-1``) has the lattice positions ``x = s (j - k / 2)``, ``j = 0..k``, with
``s = 2 L tan(beta)`` (``L2``), at ``y = L (1 - k)`` (``L1`` for layers) and height ``H0``
(``H0 - k H``). A triangular count ``n = m (m + 1) / 2`` (1, 3, 6, 10, 15, ...) fills every
row. Any other count ``n`` takes the fewest rows that hold it, ``m = ceil((sqrt(8 n + 1) - 1)
/ 2)``, fills rows ``0..m-2`` and puts the remaining ``r = n - (m - 1) m / 2`` slots
(``1 <= r < m``) in the last row, on its ``r`` middle lattice positions
``j = floor((m - r) / 2) .. floor((m - r) / 2) + r - 1`` (centred when ``m - r`` is even, half
a spacing to the left, ``-x``, when it is odd). Every slot is then a point of the same
triangular lattice, so the table stays an alpha-lattice at ``d = s`` for ``beta = 30 deg``,
nearest neighbours ``s`` apart, and the paper's assignment rule sees layers of
``1, 2, ..., m - 1, r``. ``paper-literal`` has six slots only; any other count is refused with a
:class:`FormationError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import connected_components
from scipy.spatial.distance import pdist, squareform

from .errors import FormationError

TABLES = ("paper", "paper-literal", "layers")

#: Layer index (0 = front) of each slot of the six-slot tables.
SLOT_LAYERS = (0, 1, 1, 2, 2, 2)


def row_count(count: int) -> int:
    """Number of rows ``m`` of a row table of ``count`` slots: the fewest with
    ``m (m + 1) / 2 >= count`` (see the module docstring).

    Raises
    ------
    FormationError
        If ``count`` is not a positive integer.
    """
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise FormationError(f"count: must be a positive integer, got {count!r}")
    m = int(math.ceil((math.sqrt(8 * count + 1) - 1) / 2))
    while m * (m + 1) // 2 < count:  # guard the float root
        m += 1
    while m > 1 and (m - 1) * m // 2 >= count:
        m -= 1
    return m


def row_layers(count: int = 6) -> np.ndarray:
    """Layer (row) index of each slot of a row table, front first.

    Returns
    -------
    (count,) ndarray of int
        ``[0, 1, 1, 2, 2, 2]`` for six slots; ``[0, 1, 1, 2, 2]`` for five (the last row
        holds what is left, module docstring).
    """
    m = row_count(count)
    return np.repeat(np.arange(m), np.arange(1, m + 1))[:count]


def _rows(count: int, along: float, across: float, h0: float, dh: float) -> np.ndarray:
    # Row k, member j: x = across (j - k/2), y = along (1 - k), z = h0 - k dh; a partial last
    # row of r slots takes j = floor((k + 1 - r) / 2) + 0..r-1 (the middle lattice positions).
    k = row_layers(count)
    first = k * (k + 1) // 2
    j = np.arange(count) - first
    m = int(k[-1]) + 1
    r = count - (m - 1) * m // 2
    j = np.where(k == m - 1, j + (m - r) // 2, j)
    return np.column_stack([across * (j - k / 2.0), along * (1.0 - k), h0 - k * dh])


def paper_slots(L: float, beta: float, h0: float = 0.0, count: int = 6) -> np.ndarray:
    """Corrected same-height table of the paper (the default).

    Parameters
    ----------
    L : float, [m]
        Distance between consecutive rows along the heading.
    beta : float, [rad]
        Half-angle of the wedge; the within-row spacing is ``2 L tan(beta)``.
    h0 : float, [m]
        Height of every slot above the reference level.
    count : int
        Any count >= 1 (module docstring); 6 gives the paper's table.

    Returns
    -------
    (count, 3) ndarray, [m]
        Slots in the formation frame, front first.
    """
    # (0, L), (-L t, 0), (L t, 0), (-2 L t, -L), (0, -L), (2 L t, -L), t = tan(beta)
    return _rows(count, L, 2.0 * L * math.tan(beta), h0, 0.0)


def paper_literal_slots(L: float, beta: float, h0: float = 0.0) -> np.ndarray:
    """The same-height table exactly as printed in the paper (six slots).

    Parameters
    ----------
    L : float, [m]
    beta : float, [rad]
    h0 : float, [m]
        Height of every slot above the reference level.

    Returns
    -------
    (6, 3) ndarray, [m]
        ``(0, L), (-L t, 0), (L t, 0), (-2 L t, 0), (0, -L), (2 L t, 0)`` at height ``h0``.
    """
    t = math.tan(beta)
    xy = [(0.0, L), (-L * t, 0.0), (L * t, 0.0), (-2 * L * t, 0.0), (0.0, -L), (2 * L * t, 0.0)]
    return np.column_stack([np.array(xy), np.full(6, float(h0))])


def layer_slots(h0: float, h: float, l1: float, l2: float, count: int = 6) -> np.ndarray:
    """Different-height table (this project's reading of the paper's inputs, see module doc).

    Parameters
    ----------
    h0 : float, [m]
        Height of the front (highest) layer above the reference level.
    h : float, [m]
        Height step between consecutive layers; layer ``k`` is at ``h0 - k h``.
    l1 : float, [m]
        Spacing between consecutive layers along the heading.
    l2 : float, [m]
        Spacing between neighbours within a layer.
    count : int
        Any count >= 1 (module docstring); 6 gives layers of 1, 2, 3.

    Returns
    -------
    (count, 3) ndarray, [m]
        Slots in the formation frame, front first.
    """
    return _rows(count, l1, l2, h0, h)


def rotation(heading: float) -> np.ndarray:
    """Rotation from the formation frame to the world (ENU) frame.

    Parameters
    ----------
    heading : float, [rad]
        Yaw of the formation's forward axis, counter-clockwise from east (ENU, z up):
        forward = ``(cos psi, sin psi, 0)``, right = ``(sin psi, -cos psi, 0)``.
        ``pi / 2`` (north) makes the formation frame the world frame.

    Returns
    -------
    (3, 3) ndarray
        Columns are the world directions of the formation frame's x (right), y (forward), z.
    """
    c, s = math.cos(heading), math.sin(heading)
    return np.array([[s, c, 0.0], [-c, s, 0.0], [0.0, 0.0, 1.0]])


def place(slots: np.ndarray, centre, heading: float) -> np.ndarray:
    """Place formation-frame slots in the world.

    Parameters
    ----------
    slots : (n, 3) array_like, [m]
        Slots in the formation frame.
    centre : (3,) array_like, [m]
        World position of the formation-frame origin; its ``z`` is the reference level.
    heading : float, [rad]
        See :func:`rotation`.

    Returns
    -------
    (n, 3) ndarray, [m]
        ``p_world = centre + R(heading) p_formation``.
    """
    slots = np.asarray(slots, dtype=float)
    return np.asarray(centre, dtype=float) + slots @ rotation(heading).T


def nearest_spacing(slots: np.ndarray) -> float:
    """Smallest distance between two slots.

    Parameters
    ----------
    slots : (n, 3) array_like, [m], n >= 2

    Returns
    -------
    float, [m]
    """
    return float(pdist(np.asarray(slots, dtype=float)).min())


@dataclass(frozen=True)
class LatticeReport:
    """Whether a slot table is an alpha-lattice at distance ``d`` (Olfati-Saber 2006).

    The table is an alpha-lattice when every pair of slots closer than the interaction range
    ``r = kappa d`` is exactly ``d`` apart (within ``tol``) and the proximity graph at ``r`` is
    connected (so that the alpha term holds the whole formation, not disjoint pieces).
    The answer depends on ``kappa``: the ``paper`` table is a lattice at ``beta = 30 deg``;
    for ``sin(beta) >= kappa / 2`` (36.9 deg for ``kappa = 1.2``) its within-row pairs leave
    the range and it passes at the diagonal spacing ``L / cos(beta)``, held by six
    pairs only (not rigid); for ``sin(beta) <= 1 / (2 kappa)`` the front slot has no neighbour.

    Attributes
    ----------
    spacing : float, [m]
        Nearest spacing of the table.
    d : float, [m]
        Lattice distance tested.
    kappa : float
        Interaction range over ``d``.
    neighbour_pairs : int
        Pairs closer than ``kappa d``.
    max_deviation : float, [m]
        Largest ``| ||p_i - p_j|| - d |`` over those pairs (0 when there are none).
    connected : bool
        Whether the proximity graph at ``kappa d`` is connected.
    is_lattice : bool
        ``max_deviation <= tol``, at least one neighbour pair, and ``connected``.
    """

    spacing: float
    d: float
    kappa: float
    neighbour_pairs: int
    max_deviation: float
    connected: bool
    is_lattice: bool


def lattice_report(
    slots: np.ndarray, d: float | None = None, kappa: float = 1.2, tol: float = 1e-9
) -> LatticeReport:
    """Check a slot table against the alpha-lattice condition.

    Parameters
    ----------
    slots : (n, 3) array_like, [m], n >= 2
    d : float, [m], optional
        Lattice distance; default the table's nearest spacing.
    kappa : float
        Interaction range over ``d`` (> 1); Olfati-Saber uses 1.2; the project's defaults
        ``r / d = 8.8 / 7`` give about 1.26.
    tol : float, [m]
        Allowed deviation from ``d``.

    Returns
    -------
    LatticeReport
    """
    slots = np.asarray(slots, dtype=float)
    if slots.ndim != 2 or slots.shape[0] < 2:
        raise FormationError(f"slots: need an (n, dim) array with n >= 2, got {slots.shape}")
    if not kappa > 1.0:
        raise FormationError(f"kappa: must be > 1, got {kappa}")
    dist = squareform(pdist(slots))
    spacing = float(dist[np.triu_indices(len(slots), 1)].min())
    d = spacing if d is None else float(d)
    if not d > 0.0:
        raise FormationError(f"d: must be > 0, got {d}")
    adjacent = (dist < kappa * d) & ~np.eye(len(slots), dtype=bool)
    pairs = int(adjacent.sum() // 2)
    deviation = float(np.abs(dist[adjacent] - d).max()) if pairs else 0.0
    n_parts, _ = connected_components(adjacent, directed=False)
    connected = n_parts == 1
    return LatticeReport(
        spacing=spacing,
        d=d,
        kappa=float(kappa),
        neighbour_pairs=pairs,
        max_deviation=deviation,
        connected=connected,
        is_lattice=bool(pairs > 0 and deviation <= tol and connected),
    )


def is_alpha_lattice(
    slots: np.ndarray, d: float | None = None, kappa: float = 1.2, tol: float = 1e-9
) -> bool:
    """``lattice_report(slots, d, kappa, tol).is_lattice``."""
    return lattice_report(slots, d, kappa, tol).is_lattice


def _positive(key: str, value: float) -> None:
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not (number and math.isfinite(value) and value > 0):
        raise FormationError(f"{key}: must be a finite number > 0, got {value!r}")


@dataclass(frozen=True)
class FormationSpec:
    """A formation: which table, its inputs, and where it is placed.

    Attributes
    ----------
    table : str
        One of :data:`TABLES`; ``paper`` is the corrected table (see the module docstring).
    L : float, [m]
        Row spacing of the ``paper`` tables (the paper's ``L``; not given there, 2 m chosen).
    beta : float, [rad]
        Wedge half-angle of the ``paper`` tables (the paper's ``beta``, likely its input
        ``c``; not given there, 30 deg chosen: the lattice case).
    H0 : float, [m]
        Height of the front (highest) layer above ``centre[2]``; the height of every slot
        for the ``paper`` tables.
    H : float, [m]
        Layer height step of ``layers``.
    L1, L2 : float, [m]
        Between-layer and within-layer spacing of ``layers``; the defaults make its plan
        view the ``paper`` table with the default ``L, beta``.
    centre : tuple of 3 float, [m]
        World position of the formation-frame origin (midpoint of layer 2, reference level).
    heading : float, [rad]
        Formation yaw, ENU, counter-clockwise from east; ``pi / 2``: front vehicle north.
    count : int
        Number of vehicles (6 in the paper; any count for ``paper`` and ``layers``, by the
        rule of the module docstring).
    """

    table: str = "paper"
    L: float = 2.0
    beta: float = math.radians(30.0)
    H0: float = 2.0
    H: float = 0.5
    L1: float = 2.0
    L2: float = 4.0 * math.tan(math.radians(30.0))
    centre: tuple[float, float, float] = (0.0, 0.0, 0.0)
    heading: float = math.pi / 2
    count: int = 6

    def __post_init__(self) -> None:
        if self.table not in TABLES:
            raise FormationError(f"table: must be one of {', '.join(TABLES)}, got {self.table!r}")
        for key in ("L", "H", "L1", "L2"):
            _positive(key, getattr(self, key))
        if not (isinstance(self.beta, (int, float)) and 0.0 < self.beta < math.pi / 2):
            raise FormationError(f"beta: must be in (0, pi/2) rad, got {self.beta!r}")
        if not (isinstance(self.H0, (int, float)) and math.isfinite(self.H0) and self.H0 >= 0):
            raise FormationError(f"H0: must be a finite number >= 0, got {self.H0!r}")
        centre = np.asarray(self.centre, dtype=float)
        if centre.shape != (3,) or not np.isfinite(centre).all():
            raise FormationError(f"centre: must be 3 finite numbers [m], got {self.centre!r}")
        object.__setattr__(self, "centre", tuple(float(c) for c in centre))
        if not (isinstance(self.heading, (int, float)) and math.isfinite(self.heading)):
            raise FormationError(f"heading: must be a finite angle [rad], got {self.heading!r}")
        if self.table == "paper-literal" and self.count != 6:
            raise FormationError(f"count: the paper-literal table has 6 slots, got {self.count!r}")
        rows = row_count(self.count)
        if self.table == "layers" and self.H0 - (rows - 1) * self.H < 0:
            raise FormationError(
                f"H: the lowest layer H0 - {rows - 1} H = {self.H0 - (rows - 1) * self.H:g} m "
                "is below the reference level centre[2]"
            )

    def formation_slots(self) -> np.ndarray:
        """Slots in the formation frame, ``(count, 3)`` [m], front first."""
        if self.table == "paper":
            return paper_slots(self.L, self.beta, self.H0, self.count)
        if self.table == "paper-literal":
            return paper_literal_slots(self.L, self.beta, self.H0)
        return layer_slots(self.H0, self.H, self.L1, self.L2, self.count)

    def layers(self) -> np.ndarray:
        """Layer index (0 = front) of each slot, ``(count,)`` int."""
        return row_layers(self.count)

    def slots(self) -> np.ndarray:
        """World-frame slots, ``(count, 3)`` [m]: ``place(formation_slots(), centre, heading)``."""
        return place(self.formation_slots(), self.centre, self.heading)
