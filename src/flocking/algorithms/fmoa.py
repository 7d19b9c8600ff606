"""FMOA: the fast multiagent obstacle avoidance of the FMOA paper, Sec. 3 (eqs. 5-9).

FMOA is a rule on the velocity laid over Olfati-Saber's law. The lattice (alpha) and navigation
(gamma) terms act as in Olfati-Saber; the obstacle (beta) repulsion stays as a safety net but
without its velocity-matching term (the paper's flaw (b)), added after the rule (see "Where the
repulsion acts" below). After the velocity update, an agent that meets one of the paper's cases
has its velocity turned (its speed kept):

Flocking not formed (Sec. 3.1, Figure 4), for the nearest detected obstacle whose tangent cone
contains ``p`` (an obstacle the velocity does not point into is ignored: the paper's flaw (a)):

- (a) eq. (6): the destination lies outside the cone: head straight for it. Eq. (6) as printed
  writes ``q_i - q_gamma``, which points away from the destination; the text ("avoid obstacle with
  the least deviation", toward the target) says ``q_gamma - q_i``, which is what is used. The
  printed conditions name only the destination outside on p's side; outside on the other side the
  straight ray clears the obstacle too and is treated the same.
- (b) the destination is inside the cone but nearer than the danger circle along its ray: no
  change.
- (c) eq. (7): the destination is behind the obstacle: turn to the nearer tangent (``d_t1`` for
  ``det[d_q, p] > 0``, ``d_t2`` for ``det[d_q, p] < 0``).
- (d) eq. (8): ``p`` is outside every cone but the destination is behind a detected obstacle:
  turn to the tangent on p's side, so that the navigation term cannot pull the agent in. Eq. (8)
  as printed has no test that the agent moves towards the obstacle; read literally it also turns
  an agent that the beta repulsion is pushing away back onto the tangent, every step, keeping its
  speed, and that feeds the repulsion's energy into the agent's speed without bound (measured on
  ``u-trap``: speeds above 700 m/s and an agent inside an obstacle). Case (d) therefore applies
  only while ``p . d_q > 0``, in the spirit of Sec. 3's "if it moves within the region of
  obstacle ... Otherwise, no obstacle exists".

Flocking formed (Sec. 3.2, eq. 9): the destination is ignored; ``p`` in a cone turns to the nearer
tangent, otherwise the agent just follows its neighbours.

Head-on (``det[d_q, p] = 0``): the turn goes to the destination's side of ``d_q``, and to ``d_t1``
(counter-clockwise) when that too is undecided.

Magnitude: the paper writes ``||p_i||_sigma v / ||v||_sigma``. The sigma-norm is not linear, so read
literally this changes the speed, while the text says the agents keep their speed. The default
(``magnitude = "euclidean"``) keeps ``||p_i||`` and changes the direction only;
``magnitude = "sigma"`` is the literal formula.

Speed of a turned agent (this project's reading, ``magnitude = "work"``, the default): keeping
``||p_i||`` of the updated velocity lets the obstacle repulsion pump speed into an agent that
slides along a row of obstacles (each step the repulsion's outward push is added to ``p_i``, and
the turn to the tangent keeps the larger speed: measured on ``corridor``, 31.6 m/s). ``"work"``
keeps the speed the agent had before the step, changed only by the part of the step's velocity
change along the new direction, ``min(||p_i+||, ||p_i|| + max(0, (p_i+ - p_i) . e))``: a
normal force turns the agent but does no work on it, as for a body sliding along a wall.

Stalled agents (this project's extension of the paper, ``stall = "pull"``, the default): the
cases judge the direction of ``p``, and an agent at rest in front of an obstacle with the
destination behind it (the gamma pull balanced by the beta repulsion) has none, so no case turns
it and it stays there (measured before this rule: 6 of 10 ``sparse-field`` runs settled, 3
``door`` runs failed). An agent slower than ``stall_speed`` is judged instead by the direction
of its gamma pull (``u_gamma`` without its damping part, ``-c1_gamma sigma_1(q_i - q_r)``), at
the speed the gamma term would fly it at (``||u_gamma|| / c2_gamma``, the cruise speed, at
least ``stall_speed``): pulled into a cone, it turns to the tangent at that speed and slides
round the obstacle; not turned, it keeps its own ``p_i``. ``stall = "literal"`` is the paper's
rule. (The damping part is left out because it would turn the judged direction with the
agent's own small velocity, and the side of the turn would flip every step.)

Where the repulsion acts (this project's reading, ``beta = "after"``, the default): the paper
keeps the beta agents "while alpha agent enters the dangerous region" but does not say whether
the rule turns the velocity they produce. Turned with the rest (``beta = "judged"``, the reading
before 2026-12-13), the repulsion is cancelled by every turn: an agent pushed by one obstacle's
repulsion into another's cone is turned back (to the destination or a tangent) every step, the
``"work"`` speed discards the push, and the agent drifts ever deeper into the repulsion, up to
400 m/s^2 of it; the first step that no case applies releases it at once (measured on
``dense-field``, seed 7: 1.6 to 22.4 m/s in 0.1 s, peak 23.45 m/s). With ``"after"`` the rule
judges and turns the velocity of the alpha and gamma terms (what the agent steers for) and the
beta repulsion is added after it, so a safety net that no turn cancels: the agent stays where
the repulsion is weak (the same run peaks at 8.8 m/s, 4.0 m from the nearest surface instead of
2.8 m). The judged velocity then has a direction even for an agent at rest in front of an
obstacle (its gamma pull), so the literal stall rule no longer rests there either.

Several obstacles (not in the paper): the turned direction is rotated further, in the same sense,
out of every detected danger cone (see :func:`escape_cones`). An agent whose detected cones cover
every direction (a pocket of obstacles) escapes the nearer ones first, and when even the circles
it is inside cover everything it heads straight away from the one it avoids
(:func:`escape_nearest_first`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from flocking.algorithms.backend import Backend, alpha_term, beta_term, gamma_term, get_backend
from flocking.algorithms.fmoa_cases import CASE_NAMES
from flocking.algorithms.fmoa_decision import apply_magnitude
from flocking.algorithms.fmoa_geometry import (
    danger_pairs,
)
from flocking.algorithms.params import OlfatiSaberParams, ParameterError
from flocking.core.neighborhood import Neighborhood
from flocking.model.settle import SettleRule
from flocking.model.world import SwarmState, World

FloatArray = NDArray[np.float64]

MAGNITUDES = ("work", "euclidean", "sigma")
STALL_RULES = ("pull", "literal")
BETA_ORDERS = ("after", "judged")


@dataclass(frozen=True)
class FMOAParams(OlfatiSaberParams):
    """Olfati-Saber's parameters plus FMOA's.

    Attributes
    ----------
    r_safe : float, [m]
        Safe margin around each obstacle; danger radius ``D = R_k + r_safe``.
    delta_d : float, [m]
        Flocking-formed tolerance on the distance to a neighbour,
        ``| ||q_j - q_i|| - d | <= delta_d``.
    delta_v : float, [m/s]
        Flocking-formed tolerance on the velocity difference, ``||p_j - p_i|| <= delta_v``.
    magnitude : {"work", "euclidean", "sigma"}
        Speed of a turned agent: its speed before the step plus the work of the step's
        acceleration along the new direction (default), the Euclidean speed of the updated
        velocity, or the paper's literal sigma-norm formula.
    stall : {"pull", "literal"}
        How an agent too slow to give a direction is judged: by its gamma pull (this project's
        extension, the default) or by its own velocity (the paper).
    stall_speed : float, [m/s]
        Below this speed an agent is stalled (``stall = "pull"``).
    beta : {"after", "judged"}
        Where the beta repulsion (the safety net) acts: added after the rule, so no redirect
        cancels it (this project's reading, the default), or inside the velocity the rule judges
        and turns (the reading before 2026-12-13).
    """

    r_safe: float = 2.0
    delta_d: float = SettleRule.delta_d
    delta_v: float = SettleRule.delta_v
    magnitude: str = "work"
    stall: str = "pull"
    stall_speed: float = 0.1
    beta: str = "after"

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (np.isfinite(self.r_safe) and self.r_safe >= 0):
            raise ParameterError(f"r_safe must be >= 0, got {self.r_safe}")
        for name in ("delta_d", "delta_v"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ParameterError(f"{name} must be > 0, got {v}")
        if self.magnitude not in MAGNITUDES:
            raise ParameterError(f"magnitude must be one of {MAGNITUDES}, got {self.magnitude!r}")
        if self.stall not in STALL_RULES:
            raise ParameterError(f"stall must be one of {STALL_RULES}, got {self.stall!r}")
        if self.beta not in BETA_ORDERS:
            raise ParameterError(f"beta must be one of {BETA_ORDERS}, got {self.beta!r}")
        if not (np.isfinite(self.stall_speed) and self.stall_speed > 0):
            raise ParameterError(f"stall_speed must be > 0, got {self.stall_speed}")


@dataclass(frozen=True)
class FMOA:
    """The FMOA law: Olfati-Saber's alpha, beta (no velocity matching) and gamma terms, then
    the velocity rule of Sec. 3.

    The navigation target may be one goal for every agent or one per agent (a formation's
    slots); FMOA's destination tests then use each agent's own goal.
    """

    params: FMOAParams = field(default_factory=FMOAParams)
    name: str = "fmoa"
    # resolved once, from a name or None, in __post_init__; same results to rounding
    backend: Backend = None  # type: ignore[assignment]  # see get_backend

    def __post_init__(self) -> None:
        object.__setattr__(self, "backend", get_backend(self.backend))

    @property
    def r(self) -> float:
        """Interaction range ``params.r``, [m]."""
        return self.params.r

    @property
    def obstacle_reach(self) -> float:
        """Largest distance to a sphere's surface at which the law looks at it, [m]."""
        return max(self.params.r_prime, self.params.r + self.params.r_safe)

    @property
    def label_names(self) -> dict[int, str]:
        """FMOA's case codes -> names (:data:`flocking.algorithms.fmoa_cases.CASE_NAMES`)."""
        return CASE_NAMES

    def control(self, state: SwarmState, world: World, nbrs: Neighborhood) -> FloatArray:
        """Accelerations (n, dim) [m/s^2] the rule judges: ``u_alpha + u_gamma``, plus
        ``u_beta`` (``c2_beta = 0``) with ``beta = "judged"``."""
        prm = self.params
        be = self.backend
        u = alpha_term(state.q, state.p, nbrs, prm, backend=be)
        if prm.beta == "judged":
            u += beta_term(state.q, state.p, world.obstacles, nbrs, prm, c2_beta=0.0, backend=be)
        goal = world.navigation(state)
        if goal is not None:
            u += gamma_term(state.q, state.p, goal, state.t, prm, backend=be)
        return u

    def after_rule(self, state: SwarmState, world: World, nbrs: Neighborhood) -> FloatArray | None:
        """``u_beta`` (``c2_beta = 0``) (n, dim) [m/s^2] with ``beta = "after"``, else None."""
        if self.params.beta != "after":
            return None
        prm = self.params
        return beta_term(
            state.q, state.p, world.obstacles, nbrs, prm, c2_beta=0.0, backend=self.backend
        )

    def damping(self, state: SwarmState, world: World, nbrs: Neighborhood) -> FloatArray:
        """``c2_alpha sum_j a_ij + c2_gamma`` (n,) [1/s] (the beta term has no damping here)."""
        w = self.backend.alpha_damping(state.q, nbrs, self.params)
        if world.steers:
            w += self.params.c2_gamma
        return w

    def redirect(
        self, state: SwarmState, world: World, nbrs: Neighborhood, p_next: FloatArray
    ) -> tuple[FloatArray, NDArray[np.int8]]:
        """Turn the velocities ``p_next`` (n, dim) [m/s] by the cases of Sec. 3."""
        prm = self.params
        be = self.backend
        formed = be.formed(state.q, state.p, nbrs, prm.d, prm.delta_d, prm.delta_v)
        pairs = danger_pairs(state.q, world.obstacles, prm.r_safe, prm.r, nbrs=nbrs)
        goal = world.navigation(state)
        q_gamma = None if goal is None else goal[0]
        judged, stalled = self.judged_velocities(state, goal, p_next)
        red = be.fmoa_decide(state.q, judged, formed, pairs, q_gamma, prm.r)
        floor = None
        if stalled is not None:
            floor = np.where(stalled, np.linalg.norm(judged, axis=1), 0.0)
        out = apply_magnitude(judged, red, prm.magnitude, prm.eps, state.p, floor)
        if stalled is not None:
            keep = stalled & ~red.turned
            out[keep] = p_next[keep]
        return out, red.case

    def judged_velocities(
        self, state: SwarmState, goal, p_next: FloatArray
    ) -> tuple[FloatArray, NDArray[np.bool_] | None]:
        """The velocities the cases judge (n, dim) [m/s], and which agents are stalled.

        ``stall = "pull"``: an agent with ``||p_i|| < stall_speed`` is judged by the unit
        direction of its gamma pull ``g_i``, at the speed the gamma term would fly it at,
        ``max(stall_speed, ||g_i|| / c2_gamma)`` (its cruise speed; see the module docstring).
        """
        prm = self.params
        if prm.stall == "literal" or goal is None or len(p_next) == 0:
            return p_next, None
        speed = np.linalg.norm(p_next, axis=1)
        stalled = speed < prm.stall_speed
        if not stalled.any():
            return p_next, None
        # the positional pull -c1_gamma sigma_1(q_i - q_r): u_gamma at the goal's velocity (its
        # damping part would turn the judged direction with the agent's own small velocity)
        p_goal = np.broadcast_to(goal[1], state.q.shape)
        pull = gamma_term(state.q, p_goal, goal, state.t, prm, backend=self.backend)
        size = np.linalg.norm(pull, axis=1)
        stalled &= size > 0
        cruise = size / prm.c2_gamma if prm.c2_gamma > 0 else np.zeros_like(size)
        judged = p_next.copy()
        speed_j = np.maximum(prm.stall_speed, cruise[stalled])
        judged[stalled] = pull[stalled] * (speed_j / size[stalled])[:, None]
        return judged, stalled
