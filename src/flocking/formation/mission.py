"""The formation mission of the paper's Sec. 5.3, written once against the :class:`Fleet`
protocol, so that simulation and flight run the same code.

The steps, as the paper gives them: all vehicles hover; the station reads their positions (WSN
estimates); it chooses the slots (the paper's front-then-layers rule, or an optimal assignment);
it sends each vehicle its destination, and each flies there by the guidance law; the formation
is held; then (optionally) every vehicle lands.

A vehicle lost on the way (not ``ok``: silent, landed, out of GUIDED) leaves the mission for
good, and the others follow the plan's ``on_loss``:

- ``"land"``: the transit ends and every vehicle lands;
- ``"hold"``: the others hold where they are (``loss_hold`` seconds, or to the end of the
  mission), giving way to the lost vehicles' spheres;
- ``"reassign"``: the others take new slots (:func:`~flocking.formation.link_loss.remaining_slots`)
  and fly on with a new guidance started from their observed state; the formation is then
  judged (tolerance, reached, held) over them.

With ``hold`` and ``reassign`` each lost vehicle is an obstacle for the others: a sphere at its
last observed position that grows with its possible travel
(:mod:`flocking.formation.link_loss`), handed to the guidance at every step as it will be
:func:`~flocking.formation.loss_guidance.sphere_lead` later (so the others start giving way
before the bound reaches them; the log and the metrics keep the sphere of the moment). The
guidance after a loss is the plan's law (FMOA for a ``capt`` plan: CAPT's open-loop lines start
at rest and avoid no obstacle), on the remaining vehicles only; for the hold its alpha term is
off (held vehicles are not pushed to the lattice spacing) and each vehicle's goal is where it
was at the loss, so a vehicle the growing sphere reaches is pushed out by the beta term and the
safety layer and holds at the sphere's edge, as near its hold point as the sphere lets it.
Losses may come one after another; each is handled from the state of that moment. A lost vehicle
whose link comes back stays out of the formation: it is sent a position-only hold where it is
now seen."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from flocking.formation.assignment import Assignment
from flocking.formation.fleet import Fleet, FleetError
from flocking.formation.loss_guidance import (
    hold_guidance,
    reassign_guidance,
    sphere_lead,
    spheres_of,
    widen_setpoint,
)
from flocking.formation.metrics import formation_rms_series, lost_sphere_clearance, time_below
from flocking.formation.plan import MissionPlan, make_guidance
from flocking.model.obstacles import Obstacles

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Reassignment:
    """New slots for the remaining vehicles after a loss.

    Attributes
    ----------
    t : float, [s]
        Mission time of the loss (and of the new guidance's start).
    vehicles : (m,) ndarray of int
        The remaining vehicles.
    slots : (m,) ndarray of int
        Each one's slot index in ``MissionPlan.slots``.
    assignment : Assignment
        Over the chosen slots.
    """

    t: float
    vehicles: NDArray[np.intp]
    slots: NDArray[np.intp]
    assignment: Assignment


@dataclass(frozen=True)
class MissionLog:
    """What the mission saw and decided, at the guidance rate.

    Attributes
    ----------
    t : (K,) ndarray, [s]
    q : (K, n, 3) ndarray, [m]
        Observed positions (WSN estimates when localization is on).
    goals : (n, 3) ndarray, [m]
        Each vehicle's slot at the end (NaN rows: vehicles lost; see :meth:`goals_at`).
    labels : (K, n) ndarray of int8 or None
        The law's labels (FMOA's cases) at each guidance step.
    assignment : Assignment
    t_start : float, [s]
        When the slots were assigned and the transit began.
    t_reached : float or None, [s]
        When the observed formation RMS fell below ``tolerance`` (with ``stop_when_held``: the
        start of the last stretch below it).
        After a re-assignment, over the remaining vehicles and their new slots; None after a
        ``"hold"`` loss (the formation is given up).
    lost : tuple of int
        Vehicles that stopped being ``ok`` during the mission, in the order they were lost.
    lost_at : tuple of float, [s]
        Mission time each was declared lost.
    reassignments : tuple of Reassignment
        With ``on_loss = "reassign"``, one per loss.
    goal_changes : tuple of (float, (n, 3) ndarray)
        ``(t, goals)`` from the assignment on: each vehicle's goal from ``t`` (NaN: in no
        formation; after a ``"hold"`` loss the others keep their slots as goals, which they no
        longer fly to).
    lost_radius : (K, n) ndarray or None, [m]
        Radius of each lost vehicle's sphere at each guidance step (NaN: not lost); its
        centre is ``q`` (the last observed position). None: no loss.
    q_assigned : (n, 3) ndarray or None, [m]
        The observed positions the slots were assigned from (WSN estimates when
        localization is on).
    body_radius : float, [m]
        The plan's ``body_radius``: the lost-sphere clearances are the other vehicles' bodies'.
    planning_s : float, [s]
        Wall time spent planning global guidance (grids, graphs, one search per slot, every
        plan of the mission); 0 with ``global_guidance = "off"``.
    plans : int
        Plans made: one at the assignment and one more at each re-assignment (0: off).
    paths : tuple of (k, 3) ndarray, [m]
        The first plan's path of each vehicle from where it was assigned to its slot (empty:
        off).

    The last row of ``t``, ``q`` (and ``labels``, ``lost_radius``) is the observation at the
    end of the mission's last guidance period (``t_start + duration`` when the mission runs
    its length), after which no command but the final hold is sent.
    """

    t: FloatArray
    q: FloatArray
    goals: FloatArray
    labels: NDArray[np.int8] | None
    assignment: Assignment
    t_start: float
    t_reached: float | None
    lost: tuple[int, ...] = ()
    lost_at: tuple[float, ...] = ()
    reassignments: tuple[Reassignment, ...] = ()
    goal_changes: tuple[tuple[float, FloatArray], ...] = ()
    lost_radius: FloatArray | None = None
    q_assigned: FloatArray | None = None
    body_radius: float = 0.0
    planning_s: float = 0.0
    plans: int = 0
    paths: tuple[FloatArray, ...] = ()

    def planning_metrics(self) -> dict[str, float | int]:
        """``planning_s`` and ``replans`` (plans after the first) of global guidance."""
        return {"planning_s": self.planning_s, "replans": max(self.plans - 1, 0)}

    def goals_at(self, t: FloatArray) -> FloatArray:
        """Each vehicle's goal at times ``t`` (T,) [s], (T, n, 3) [m]."""
        t = np.asarray(t, dtype=float)
        changes = self.goal_changes or ((self.t_start, self.goals),)
        starts = np.array([c[0] for c in changes])
        table = np.stack([c[1] for c in changes])
        k = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(changes) - 1)
        return table[k]

    def lost_sphere_list(self) -> list[tuple[FloatArray, float]]:
        """``(centre, largest radius)`` of each lost vehicle's sphere, [m]."""
        if self.lost_radius is None:
            return []
        out = []
        for j in self.lost:
            r = self.lost_radius[:, j]
            if np.isfinite(r).any():
                k = int(np.nanargmax(r))
                out.append((self.q[k, j], float(r[k])))
        return out

    def loss_metrics(self, t: FloatArray, q: FloatArray, tolerance: float) -> dict:
        """The link-loss entries of ``metrics.json``, from the true (or reported) flight.

        Parameters
        ----------
        t : (T,) ndarray, [s]
        q : (T, n, 3) ndarray, [m]
        tolerance : float, [m]

        Returns
        -------
        dict
            ``lost`` (vehicle indices), ``lost_at`` and ``reassigned_at`` [s from the
            assignment], ``time_to_reformation`` [s from the last re-assignment until the
            RMS of the remaining vehicles stays below ``tolerance``; None: never or no
            re-assignment], ``lost_sphere_min_clearance`` [m, smallest distance of another
            vehicle's body (``body_radius`` about its centre) from a lost vehicle's sphere;
            None: no loss] and ``lost_sphere_inside_steps`` (guidance steps x vehicles whose
            body is inside one).
        """
        out = {
            "lost": [int(i) for i in self.lost],
            "lost_at": [float(x - self.t_start) for x in self.lost_at],
            "reassigned_at": [float(r.t - self.t_start) for r in self.reassignments],
            "time_to_reformation": None,
            "lost_sphere_min_clearance": None,
            "lost_sphere_inside_steps": 0,
        }
        if self.reassignments:
            t_re = self.reassignments[-1].t
            after = t >= t_re - 1e-9
            rms = formation_rms_series(q[after], self.goals_at(t[after]))
            out["time_to_reformation"] = time_below(t[after] - t_re, rms, tolerance)
        if self.lost_radius is not None:
            c = lost_sphere_clearance(t, q, self.t, self.q, self.lost_radius) - self.body_radius
            if np.isfinite(c).any():
                out["lost_sphere_min_clearance"] = float(np.nanmin(c))
                out["lost_sphere_inside_steps"] = int(
                    np.count_nonzero(np.nan_to_num(c, nan=1.0) < 0)
                )
        return out


def formation_rms(q: FloatArray, goals: FloatArray) -> float:
    """Root mean square distance of vehicles ``q`` (n, 3) from their slots, [m]."""
    return float(np.sqrt(np.mean(np.sum((q - goals) ** 2, axis=1))))


def fly_formation(fleet: Fleet, plan: MissionPlan) -> MissionLog:
    """Fly ``plan`` with ``fleet``: take off (or hover), assign, transit, hold, land.

    The guidance runs on deadlines ``t_start + k / guidance_hz``, so a slow step on a wall-clock
    fleet does not stretch the mission. A vehicle that stops being ``ok`` (lost, landed) is
    handled by ``plan.on_loss`` (see the module docstring). Whatever ends the mission, an error
    or Ctrl-C included, the last command is a position-only hold (no velocity or acceleration
    feed-forward left in force). With ``plan.perceive`` the guidance is given no obstacle but
    ``fleet.perceived_obstacles()`` (the cameras' confirmed spheres), read at every guidance
    step; ``plan.obstacles`` stay the truth the flight is judged on.
    """
    perceived = _perceiver(fleet, plan)  # refused before anything flies
    if plan.takeoff_altitude is not None:
        fleet.takeoff(plan.takeoff_altitude, plan.takeoff_timeout)
    obs = fleet.observe()
    if not obs.ok.all():
        raise FleetError(f"no position for vehicles {np.flatnonzero(~obs.ok).tolist()}")
    n = fleet.n
    truth = plan
    if perceived is not None:
        # the guidance knows no obstacle but what the cameras report, step by step
        plan = replace(plan, obstacles=Obstacles.none(3))
    guidance, chosen = make_guidance(plan, obs.q, obs.t)
    guides = [getattr(guidance, "guide", None)]  # global guidance of every plan, for the log
    q_assigned = np.array(obs.q, dtype=float)
    goals = chosen.goals(plan.slots)
    changes = [(obs.t, goals.copy())]
    dt = 1.0 / plan.guidance_hz
    t_start = obs.t
    last_step = int(round(plan.duration * plan.guidance_hz))
    ts, qs, labels, radii = [], [], [], []
    t_reached = None
    active = np.ones(n, dtype=bool)
    holding = False
    lost: list[int] = []
    lost_at: list[float] = []
    reassigned: list[Reassignment] = []
    cmd_v = np.zeros((n, 3))  # each vehicle's last commanded velocity [m/s]
    k = 0
    try:
        while k <= last_step:
            fleet.wait_until(t_start + k * dt)
            obs = fleet.observe()
            ts.append(obs.t)
            qs.append(obs.q)
            if k == last_step:
                # the end of the last guidance period: observed, not commanded, so that a
                # mission of `duration` s records its last frame at t_start + duration
                labels.append(labels[-1] if labels else None)
                radii.append(
                    np.full(n, np.nan)
                    if active.all()
                    else spheres_of(plan, ~active, obs, cmd_v).radius_row(n)
                )
                break
            newly = active & ~obs.ok
            if newly.any():
                active &= obs.ok
                lost += np.flatnonzero(newly).tolist()
                lost_at += [obs.t] * int(newly.sum())
                goals = np.where(active[:, None], goals, np.nan)
                if plan.on_loss == "land" or not active.any():
                    labels.append(labels[-1] if labels else None)
                    radii.append(spheres_of(plan, ~active, obs, cmd_v).radius_row(n))
                    changes.append((obs.t, goals.copy()))
                    break
                rows = np.flatnonzero(active)
                spheres = spheres_of(plan, ~active, obs, cmd_v)
                if plan.on_loss == "hold":
                    guidance = hold_guidance(plan, obs.q[rows])
                    holding = True
                    t_reached = None
                    if plan.loss_hold is not None:
                        last_step = k + int(round(plan.loss_hold * plan.guidance_hz))
                else:
                    guidance, slot_of, chosen_now = reassign_guidance(plan, obs.q[rows], spheres)
                    guides.append(guidance.guide)
                    goals[rows] = plan.slots[slot_of]
                    reassigned.append(Reassignment(obs.t, rows, slot_of, chosen_now))
                    t_reached = None
                changes.append((obs.t, goals.copy()))
                fleet.show_goals(goals)
            rows = np.flatnonzero(active)
            seen = plan.obstacles if perceived is None else perceived()
            if active.all():
                if perceived is not None:
                    guidance.set_obstacles(seen)
                setpoint, lab = guidance.setpoints(obs.t, obs.q, obs.p)
                radii.append(np.full(n, np.nan))
            else:
                ahead = spheres_of(plan, ~active, obs, cmd_v, sphere_lead(plan))
                guidance.set_obstacles(ahead.obstacles(seen))
                sub, lab_sub = guidance.setpoints(obs.t, obs.q[rows], obs.p[rows])
                setpoint = widen_setpoint(sub, rows, obs.q)
                radii.append(spheres_of(plan, ~active, obs, cmd_v).radius_row(n))
                lab = None
                if lab_sub is not None:
                    lab = np.full(n, -1, dtype=np.int8)
                    lab[rows] = lab_sub
            fleet.command(setpoint)
            if setpoint.velocity is not None:
                v = np.asarray(setpoint.velocity, dtype=float)
                cmd_v[active] = np.nan_to_num(v[active])
            labels.append(lab)
            k += 1
            if holding:
                continue
            reached = formation_rms(obs.q[rows], goals[rows]) < plan.tolerance
            if reached and t_reached is None:
                t_reached = obs.t
            if not reached and plan.stop_when_held:
                t_reached = None
            if plan.stop_when_held and t_reached is not None and obs.t - t_reached >= plan.hold:
                break
    finally:
        fleet.hold()
    if plan.land or (lost and plan.on_loss == "land"):
        fleet.land(plan.land_timeout)
    return MissionLog(
        np.array(ts), np.stack(qs), goals, _labels(labels), chosen, t_start, t_reached,
        tuple(lost), tuple(lost_at), tuple(reassigned), tuple(changes),
        np.stack(radii) if lost else None, q_assigned, truth.body_radius,
        sum(g.stats.planning_s for g in guides if g is not None),
        sum(g is not None for g in guides),
        tuple(guides[0].paths_from(q_assigned)) if guides[0] is not None else (),
    )  # fmt: skip


def _perceiver(fleet: Fleet, plan: MissionPlan):
    """With ``plan.perceive``, the fleet's ``perceived_obstacles`` (the cameras' obstacles,
    read at every guidance step); otherwise None (the plan's obstacles are known)."""
    if not plan.perceive:
        return None
    get = getattr(fleet, "perceived_obstacles", None)
    if get is None:
        raise FleetError("perceive: this fleet has no cameras (perceived_obstacles)")
    if plan.guidance == "capt":
        raise FleetError("perceive: capt flies open-loop lines and avoids no obstacle")
    return get


def _labels(labels: list) -> NDArray[np.int8] | None:
    """(K, n) labels, -1 where a step had none (a CAPT plan that turns to FMOA after a loss
    has none before it); None when no step had any."""
    given = [lab for lab in labels if lab is not None]
    if not given:
        return None
    width = len(given[0])
    rows = [np.full(width, -1) if lab is None else lab for lab in labels]
    return np.stack(rows).astype(np.int8)
