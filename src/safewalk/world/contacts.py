"""Contact truth between the robot and the boxes: which body touched which box, when, how hard.

Ground truth from MuJoCo's contact list, for metrics only (the controller never imports this
module; ``tests/test_layers.py`` guards that). Every control tick the ledger scans the active
contacts for robot–box pairs and adds, per (robot body, box), the magnitude of the contact
force ‖f‖ (normal and friction, ``mj_contactForce``) times the tick's duration to the current
*contact event*: an interval during which that body keeps touching that box, allowing gaps up
to ``merge_gap_s`` (a foot sliding along a face loses and regains contact within a few steps).
An event records its start and end [s], impulse ∫‖f‖ dt [N·s], peak force [N], the phase the
robot was in when it began (``probing`` or ``navigation``) and, for a leg body, whether that
leg was swinging or in stance then. So a fall reads as "the swinging left foot met the light
box 0.4 s before" or "the stance shin leaned on the box for 3 s" without a replay.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numba
import numpy as np
from numpy.typing import NDArray

from safewalk.geometry import vector_norm
from safewalk.kernel_types import I1, I1_32_ANY, I2, I8

__all__ = ["ContactEvent", "ContactLedger", "robot_box_pairs_nb"]

MERGE_GAP_S = 0.05
"""Longest break in contact that still counts as the same event [s]."""
MAX_EVENTS = 200
"""Events kept per episode; later ones are counted, not kept."""


@numba.njit((I1_32_ANY, I1_32_ANY, I1_32_ANY, I8, I1, I1, I2), cache=True)
def robot_box_pairs_nb(geom1: NDArray[np.int32], geom2: NDArray[np.int32],
                       efc_address: NDArray[np.int32], ncon: int,
                       robot_body_of_geom: NDArray[np.intp], box_of_geom: NDArray[np.intp],
                       out: NDArray[np.intp]) -> int:
    """The active contacts that join a robot geom to a box geom.

    Args:
        geom1: ``MjData.contact.geom1``.
        geom2: ``MjData.contact.geom2``.
        efc_address: ``MjData.contact.efc_address`` (< 0: excluded, no force).
        ncon: Number of contacts.
        robot_body_of_geom: Per geom id, the robot body index it belongs to, or −1.
        box_of_geom: Per geom id, the box index it belongs to, or −1.
        out: At least ``(ncon, 3)``; its first k rows receive (contact index, robot body
            index, box index). A buffer the caller keeps: no array is made per call.

    Returns:
        k, the number of such contacts.

    Raises:
        ValueError: Mismatched tables, ``out`` too small or a geom id outside the tables.
    """
    n_geom = robot_body_of_geom.shape[0]
    if box_of_geom.shape[0] != n_geom:
        raise ValueError("robot_box_pairs_nb: mismatched geom tables")
    if out.shape[0] < ncon or out.shape[1] != 3:
        raise ValueError("robot_box_pairs_nb: out must hold (ncon, 3) rows")
    k = 0
    for i in range(ncon):
        g1, g2 = geom1[i], geom2[i]
        if not (0 <= g1 < n_geom and 0 <= g2 < n_geom):
            raise ValueError("robot_box_pairs_nb: contact geom id outside the model")
        if efc_address[i] < 0:
            continue
        body, box = robot_body_of_geom[g1], box_of_geom[g2]
        if body < 0 or box < 0:
            body, box = robot_body_of_geom[g2], box_of_geom[g1]
        if body < 0 or box < 0:
            continue
        out[k, 0], out[k, 1], out[k, 2] = i, body, box
        k += 1
    return k


@dataclass
class ContactEvent:
    """One interval of contact between a robot body and a box.

    Attributes:
        box: Box name.
        body: Robot body name (MuJoCo's, e.g. ``left-foot``).
        start_s: First tick in contact [s].
        end_s: Last tick in contact [s].
        impulse_ns: ∫‖f‖ dt over the event [N·s].
        peak_force_n: Largest ‖f‖ [N].
        phase: ``probing`` or ``navigation`` when it began.
        leg_role: ``swing`` or ``stance`` for a leg body when it began, else ``""``.
    """

    box: str
    body: str
    start_s: float
    end_s: float
    impulse_ns: float
    peak_force_n: float
    phase: str
    leg_role: str

    def as_dict(self) -> dict[str, float | str]:
        """The event for ``summary.json`` (times and forces rounded to what they resolve)."""
        return {"box": self.box, "body": self.body, "start_s": round(self.start_s, 3),
                "end_s": round(self.end_s, 3), "impulse_ns": round(self.impulse_ns, 3),
                "peak_force_n": round(self.peak_force_n, 1), "phase": self.phase,
                "leg_role": self.leg_role}


class ContactLedger:
    """The robot–box contact events of one episode (module docstring).

    Args:
        model: Compiled model.
        robot_geoms: The robot's geom ids.
        box_geoms: One geom id per box.
        box_names: The boxes' names, in the order of ``box_geoms``.
        foot_geoms: The foot geom of each leg (left, right): a body on the chain from the
            base to a foot belongs to that leg.
        pelvis_body: The floating base's body id (on no leg).
        merge_gap_s: Longest break that still continues an event [s].
    """

    def __init__(self, model: mujoco.MjModel, robot_geoms: NDArray[np.integer],
                 box_geoms: NDArray[np.integer], box_names: tuple[str, ...],
                 foot_geoms: NDArray[np.integer], pelvis_body: int,
                 merge_gap_s: float = MERGE_GAP_S) -> None:
        self.model = model
        self.box_names = box_names
        self.merge_gap_s = merge_gap_s
        bodies = sorted({int(model.geom_bodyid[g]) for g in robot_geoms})
        self.body_names = tuple(model.body(b).name for b in bodies)
        leg_of_body: dict[int, int] = {}
        for leg, geom in enumerate(foot_geoms):
            body = int(model.geom_bodyid[geom])
            while body != pelvis_body and body > 0:
                leg_of_body[body] = leg
                body = int(model.body_parentid[body])
        self._body_leg = [leg_of_body.get(b, -1) for b in bodies]
        self._robot_body_of_geom = np.full(model.ngeom, -1, dtype=np.intp)
        for g in robot_geoms:
            self._robot_body_of_geom[g] = bodies.index(int(model.geom_bodyid[g]))
        self._box_of_geom = np.full(model.ngeom, -1, dtype=np.intp)
        for j, g in enumerate(box_geoms):
            self._box_of_geom[g] = j
        self.events: list[ContactEvent] = []
        self.dropped = 0  # events beyond MAX_EVENTS
        self._open: dict[tuple[int, int], ContactEvent] = {}
        self._force = np.zeros(6)
        # (contact, robot body, box) rows of the robot–box contacts, grown to the contact count.
        self._pairs = np.empty((0, 3), dtype=np.intp)

    def update(self, data: mujoco.MjData, dt: float, probing: bool, swing: int) -> None:
        """Account for a control tick of ``dt`` [s] ending at ``data`` (a completed step).

        Args:
            data: The simulation after the tick's last step.
            dt: The tick's duration [s].
            probing: Whether the robot is probing.
            swing: The swing leg (0 left, 1 right), or −1 in double support.
        """
        t = float(data.time)
        if self._open:
            for key, event in list(self._open.items()):
                if t - event.end_s > self.merge_gap_s:
                    del self._open[key]
        ncon = data.ncon
        if ncon:
            if ncon > self._pairs.shape[0]:
                self._pairs = np.empty((2 * ncon, 3), dtype=np.intp)
            contact = data.contact
            k = robot_box_pairs_nb(contact.geom1, contact.geom2, contact.efc_address, ncon,
                                   self._robot_body_of_geom, self._box_of_geom, self._pairs)
            if k:
                self._add(data, t, dt, self._pairs[:k].tolist(), probing, swing)

    def _add(self, data: mujoco.MjData, t: float, dt: float, pairs: list[list[int]],
             probing: bool, swing: int) -> None:
        force = self._force
        totals: dict[tuple[int, int], float] = {}
        for contact, body, box in pairs:
            mujoco.mj_contactForce(self.model, data, contact, force)
            key = (body, box)
            totals[key] = totals.get(key, 0.0) + vector_norm(force[:3])
        for key, magnitude in totals.items():
            event = self._open.get(key)
            if event is None:
                leg = self._body_leg[key[0]]
                role = "" if leg < 0 or swing < 0 else ("swing" if leg == swing else "stance")
                event = ContactEvent(self.box_names[key[1]], self.body_names[key[0]], t, t,
                                     0.0, 0.0, "probing" if probing else "navigation", role)
                self._open[key] = event
                if len(self.events) < MAX_EVENTS:
                    self.events.append(event)
                else:
                    self.dropped += 1
            event.end_s = t
            event.impulse_ns += magnitude * dt
            event.peak_force_n = max(event.peak_force_n, magnitude)

    def totals(self) -> dict[str, dict[str, float]]:
        """Impulse per box and robot body over the kept events [N·s]."""
        out: dict[str, dict[str, float]] = {name: {} for name in self.box_names}
        for event in self.events:
            per_box = out[event.box]
            per_box[event.body] = round(per_box.get(event.body, 0.0) + event.impulse_ns, 3)
        return out

    def before(self, t: float, window_s: float) -> list[ContactEvent]:
        """The events in contact at some time in [t − window_s, t]."""
        return [e for e in self.events if e.end_s >= t - window_s and e.start_s <= t]
