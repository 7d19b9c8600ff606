"""Reference-node layouts: the paper's 23-node room, a box, a 2D floor, and user TOML files.

Built-in layouts
----------------
``paper-room``
    The paper places 23 WSN nodes in its room (Figure 9(b)) without giving coordinates.
    Assumed here: a 10 m x 8 m x 3 m room, origin at a floor corner, z up;
    9 nodes on the ceiling (z = 3) on a 3 x 3 grid x in {2, 5, 8}, y in {2, 4, 6};
    4 nodes in the floor corners (z = 0);
    6 on the long walls (y = 0 and y = 8) at x in {2.5, 5, 7.5};
    4 on the short walls (x = 0 and x = 10) at y in {2.7, 5.3};
    wall nodes alternate between z = 1 and z = 2 so no wall row is coplanar with another.
``box``
    The 8 corners of the same 10 m x 8 m x 3 m room.
``floor-2d``
    2D: a 10 m x 8 m floor with nodes in the 4 corners and at the 4 wall midpoints.

All built-ins use sigma = 0.1 m per node unless overridden.

File format (TOML)
------------------
::

    name = "my-lab"                # optional, default: the file name
    description = "..."            # optional
    sigma = 0.1                    # optional default range noise for all nodes [m]

    [room]                         # optional, default: bounding box of the nodes
    min = [0.0, 0.0, 0.0]
    max = [6.0, 5.0, 2.5]

    [[node]]
    id = 1                         # integer, unique
    position = [0.0, 0.0, 2.5]     # 2 or 3 numbers [m], same count for every node
    sigma = 0.05                   # optional [m], > 0
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from .errors import LocalizationError
from .geometry import check_anchors
from .ranging import ReferenceNode

__all__ = [
    "BUILTIN_LAYOUTS",
    "DEFAULT_SIGMA",
    "Layout",
    "LayoutError",
    "box_layout",
    "builtin_layout",
    "floor_2d_layout",
    "layout_from_dict",
    "layout_to_toml",
    "make_layout",
    "paper_room_layout",
]

#: Range noise standard deviation of the built-in layouts [m].
DEFAULT_SIGMA = 0.1


class LayoutError(LocalizationError):
    """Invalid layout definition (one-line message naming the source)."""


@dataclass(frozen=True)
class Layout:
    """Reference nodes in a room.

    Attributes
    ----------
    name : str
    nodes : tuple of ReferenceNode
    room_min, room_max : tuple of float, [m]
        Opposite corners of the axis-aligned room (unknown nodes are sampled inside).
    description : str
    """

    name: str
    nodes: tuple[ReferenceNode, ...]
    room_min: tuple[float, ...]
    room_max: tuple[float, ...]
    description: str = ""

    @property
    def dim(self) -> int:
        """Space dimension of the room."""
        return len(self.room_min)

    @property
    def anchors(self) -> np.ndarray:
        """(m, dim) ndarray, [m]: node positions."""
        return np.array([n.position for n in self.nodes], dtype=float)

    @property
    def sigmas(self) -> np.ndarray:
        """(m,) ndarray, [m]: node noise standard deviations."""
        return np.array([n.sigma for n in self.nodes], dtype=float)

    @property
    def ids(self) -> np.ndarray:
        """(m,) ndarray of int: node IDs."""
        return np.array([n.id for n in self.nodes], dtype=int)

    def with_sigma(self, sigma: float) -> Layout:
        """Copy with every node's ``sigma`` set to ``sigma`` [m]."""
        if not (np.isfinite(sigma) and sigma > 0):
            raise LayoutError(f"sigma must be > 0, got {sigma}")
        return replace(self, nodes=tuple(replace(n, sigma=float(sigma)) for n in self.nodes))


def make_layout(
    name: str,
    nodes: Sequence[ReferenceNode],
    room_min: Sequence[float] | None = None,
    room_max: Sequence[float] | None = None,
    description: str = "",
    *,
    source: str | None = None,
) -> Layout:
    """Build and validate a :class:`Layout`.

    Parameters
    ----------
    name : str
    nodes : sequence of ReferenceNode
        At least ``dim + 1``, unique IDs, distinct, not all collinear (2D) / coplanar (3D).
    room_min, room_max : (dim,) sequence of float, [m], optional
        Room corners; default the nodes' bounding box. Must contain every node.
    description : str
    source : str, optional
        Prefix of error messages (e.g. the file name).

    Returns
    -------
    Layout

    Raises
    ------
    LayoutError
    """
    where = f"{source}: " if source else f"layout {name!r}: "
    if not nodes:
        raise LayoutError(f"{where}no nodes")
    dims = {len(n.position) for n in nodes}
    if len(dims) != 1:
        raise LayoutError(f"{where}nodes mix 2D and 3D positions")
    dim = dims.pop()
    ids = [n.id for n in nodes]
    seen: set[int] = set()
    for i in ids:
        if i in seen:
            raise LayoutError(f"{where}duplicate node id {i}")
        seen.add(i)
    anchors = np.array([n.position for n in nodes], dtype=float)
    try:
        check_anchors(anchors, labels=np.array(ids))
    except LocalizationError as exc:
        raise LayoutError(f"{where}{exc}".replace("reference nodes ", "nodes ")) from None
    lo = anchors.min(axis=0) if room_min is None else np.asarray(room_min, dtype=float)
    hi = anchors.max(axis=0) if room_max is None else np.asarray(room_max, dtype=float)
    if lo.shape != (dim,) or hi.shape != (dim,):
        raise LayoutError(f"{where}room min/max must have {dim} numbers")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi > lo)):
        raise LayoutError(f"{where}room max must exceed room min in every coordinate")
    tol = 1e-9 * (1.0 + float(np.abs(hi - lo).max()))
    outside = np.flatnonzero(np.any((anchors < lo - tol) | (anchors > hi + tol), axis=1))
    if outside.size:
        raise LayoutError(f"{where}node {ids[outside[0]]} lies outside the room")
    return Layout(
        name=name,
        nodes=tuple(nodes),
        room_min=tuple(float(v) for v in lo),
        room_max=tuple(float(v) for v in hi),
        description=description,
    )


def _number_list(value: object, what: str, where: str) -> list[float]:
    ok = isinstance(value, list) and all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in value
    )
    if not ok:
        raise LayoutError(f"{where}{what} must be a list of numbers")
    vals = [float(v) for v in value]
    if not all(np.isfinite(vals)):
        raise LayoutError(f"{where}{what} must be finite")
    return vals


def _positive(value: object, what: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise LayoutError(f"{where}{what} must be a number")
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise LayoutError(f"{where}{what} must be > 0, got {value}")
    return v


_TOP_KEYS = {"name", "description", "sigma", "room", "node"}
_ROOM_KEYS = {"min", "max"}
_NODE_KEYS = {"id", "position", "sigma"}


def _unknown_keys(d: Mapping, allowed: set[str], what: str, where: str) -> None:
    extra = sorted(set(d) - allowed)
    if extra:
        raise LayoutError(
            f"{where}unknown key {extra[0]!r} in {what} (allowed: {', '.join(sorted(allowed))})"
        )


def layout_from_dict(data: Mapping, *, source: str = "layout", name: str | None = None) -> Layout:
    """Build a layout from parsed TOML (see the module docstring for the format).

    Parameters
    ----------
    data : mapping
        The parsed document.
    source : str
        Where it came from, for error messages.
    name : str, optional
        Fallback name when the document has no ``name``.

    Returns
    -------
    Layout

    Raises
    ------
    LayoutError
        One line: ``"<source>: <what is wrong>"``.
    """
    where = f"{source}: "
    if not isinstance(data, Mapping):
        raise LayoutError(f"{where}expected a table at the top level")
    _unknown_keys(data, _TOP_KEYS, "the top level", where)
    lname = data.get("name", name if name is not None else source)
    if not isinstance(lname, str) or not lname:
        raise LayoutError(f"{where}name must be a non-empty string")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise LayoutError(f"{where}description must be a string")
    default_sigma = _positive(data["sigma"], "sigma", where) if "sigma" in data else DEFAULT_SIGMA
    raw_nodes = data.get("node")
    if not isinstance(raw_nodes, list) or not raw_nodes:
        raise LayoutError(f"{where}no [[node]] entries")
    nodes = []
    for k, nd in enumerate(raw_nodes, start=1):
        what = f"[[node]] #{k}"
        if not isinstance(nd, Mapping):
            raise LayoutError(f"{where}{what} must be a table")
        _unknown_keys(nd, _NODE_KEYS, what, where)
        if "id" not in nd:
            raise LayoutError(f"{where}{what} has no id")
        nid = nd["id"]
        if isinstance(nid, bool) or not isinstance(nid, int):
            raise LayoutError(f"{where}{what}: id must be an integer, got {nid!r}")
        what = f"node {nid}"
        if "position" not in nd:
            raise LayoutError(f"{where}{what} has no position")
        pos = _number_list(nd["position"], f"{what} position", where)
        if len(pos) not in (2, 3):
            raise LayoutError(f"{where}{what} position must have 2 or 3 numbers, got {len(pos)}")
        sig = _positive(nd["sigma"], f"{what} sigma", where) if "sigma" in nd else default_sigma
        nodes.append(ReferenceNode(id=nid, position=tuple(pos), sigma=sig))
    dim = len(nodes[0].position)
    for nd in nodes:
        if len(nd.position) != dim:
            raise LayoutError(
                f"{where}node {nd.id} position has {len(nd.position)} numbers, "
                f"node {nodes[0].id} has {dim}"
            )
    lo = hi = None
    if "room" in data:
        room = data["room"]
        if not isinstance(room, Mapping):
            raise LayoutError(f"{where}[room] must be a table")
        _unknown_keys(room, _ROOM_KEYS, "[room]", where)
        if "min" not in room or "max" not in room:
            raise LayoutError(f"{where}[room] needs both min and max")
        lo = _number_list(room["min"], "room min", where)
        hi = _number_list(room["max"], "room max", where)
        if len(lo) != dim or len(hi) != dim:
            raise LayoutError(f"{where}room min/max must have {dim} numbers like the nodes")
    return make_layout(lname, nodes, lo, hi, desc, source=source)


def _fmt(v: float) -> str:
    return repr(float(v))


def layout_to_toml(layout: Layout) -> str:
    """Serialise a layout in the TOML file format (round-trips through
    :func:`layout_from_dict`).

    Returns
    -------
    str
    """
    lines = [f"name = {layout.name!r}".replace("'", '"')]
    if layout.description:
        lines.append('description = "' + layout.description.replace('"', '\\"') + '"')
    lines += [
        "",
        "[room]",
        "min = [" + ", ".join(_fmt(v) for v in layout.room_min) + "]",
        "max = [" + ", ".join(_fmt(v) for v in layout.room_max) + "]",
    ]
    for n in layout.nodes:
        lines += [
            "",
            "[[node]]",
            f"id = {n.id}",
            "position = [" + ", ".join(_fmt(v) for v in n.position) + "]",
            f"sigma = {_fmt(n.sigma)}",
        ]
    return "\n".join(lines) + "\n"


def paper_room_layout(sigma: float = DEFAULT_SIGMA) -> Layout:
    """The assumed 23-node room of the paper (see the module docstring).

    Parameters
    ----------
    sigma : float, [m]
        Range noise of every node.

    Returns
    -------
    Layout
        10 m x 8 m x 3 m, 23 nodes.
    """
    pos: list[tuple[float, float, float]] = []
    # 9 ceiling nodes, 3 x 3 grid at z = 3.
    pos += [(x, y, 3.0) for y in (2.0, 4.0, 6.0) for x in (2.0, 5.0, 8.0)]
    # 4 floor corners, z = 0.
    pos += [(0.0, 0.0, 0.0), (10.0, 0.0, 0.0), (10.0, 8.0, 0.0), (0.0, 8.0, 0.0)]
    # 6 long-wall nodes (y = 0, y = 8), heights alternating 1 m / 2 m.
    pos += [(2.5, 0.0, 1.0), (5.0, 0.0, 2.0), (7.5, 0.0, 1.0)]
    pos += [(2.5, 8.0, 2.0), (5.0, 8.0, 1.0), (7.5, 8.0, 2.0)]
    # 4 short-wall nodes (x = 0, x = 10).
    pos += [(0.0, 2.7, 2.0), (0.0, 5.3, 1.0), (10.0, 2.7, 1.0), (10.0, 5.3, 2.0)]
    nodes = [ReferenceNode(id=i + 1, position=p, sigma=sigma) for i, p in enumerate(pos)]
    return make_layout(
        "paper-room",
        nodes,
        (0.0, 0.0, 0.0),
        (10.0, 8.0, 3.0),
        "23 WSN nodes in a 10 m x 8 m x 3 m room: 9 ceiling, 4 floor corners, 10 walls",
    )


def box_layout(size: Sequence[float] = (10.0, 8.0, 3.0), sigma: float = DEFAULT_SIGMA) -> Layout:
    """Nodes in the 8 corners of a box with one corner at the origin.

    Parameters
    ----------
    size : (3,) sequence of float, [m]
    sigma : float, [m]

    Returns
    -------
    Layout
    """
    sx, sy, sz = (float(v) for v in size)
    pos = [(x, y, z) for z in (0.0, sz) for y in (0.0, sy) for x in (0.0, sx)]
    nodes = [ReferenceNode(id=i + 1, position=p, sigma=sigma) for i, p in enumerate(pos)]
    return make_layout(
        "box",
        nodes,
        (0.0, 0.0, 0.0),
        (sx, sy, sz),
        f"8 corners of a {sx:g} x {sy:g} x {sz:g} m box",
    )


def floor_2d_layout(size: Sequence[float] = (10.0, 8.0), sigma: float = DEFAULT_SIGMA) -> Layout:
    """2D layout: 4 corners and 4 wall midpoints of a rectangular floor.

    Parameters
    ----------
    size : (2,) sequence of float, [m]
    sigma : float, [m]

    Returns
    -------
    Layout
    """
    sx, sy = (float(v) for v in size)
    pos = [(0.0, 0.0), (sx, 0.0), (sx, sy), (0.0, sy)]
    pos += [(sx / 2, 0.0), (sx, sy / 2), (sx / 2, sy), (0.0, sy / 2)]
    nodes = [ReferenceNode(id=i + 1, position=p, sigma=sigma) for i, p in enumerate(pos)]
    return make_layout(
        "floor-2d", nodes, (0.0, 0.0), (sx, sy), f"2D {sx:g} x {sy:g} m floor, corners + midpoints"
    )


#: Names accepted by :func:`builtin_layout`.
BUILTIN_LAYOUTS = ("paper-room", "box", "floor-2d")


def builtin_layout(name: str) -> Layout:
    """A built-in layout by name (see :data:`BUILTIN_LAYOUTS`).

    Raises
    ------
    LayoutError
        Unknown name.
    """
    makers = {"paper-room": paper_room_layout, "box": box_layout, "floor-2d": floor_2d_layout}
    if name not in makers:
        raise LayoutError(
            f"unknown layout {name!r}; built-in layouts: {', '.join(BUILTIN_LAYOUTS)} "
            "(or give a .toml file)"
        )
    return makers[name]()
