"""The elbow brake of B simulations: latency, lock, slip above its rating, re-lock.

Each variant's brake is released, locked or slipping:

* **locked**: the ``brake`` joint equality holds the elbow at its lock angle (the elbow
  angle when it locked, written into ``eq_data[brake, 0]`` of that variant's model,
  relative to qpos0);
* **slipping**: the equality is off and the elbow's ``dof_frictionloss`` (in that variant's
  model) is the kinetic torque T_k = ``brake_kinetic_ratio`` x holding torque: MuJoCo's
  friction constraint opposes the slip with at most T_k, and sticks inside the solver;
* **released**: neither.

Transitions, per variant:

* an engage command takes effect at the first control sample at or after command time +
  latency: the brake locks if the elbow turns slower than the re-lock rate, else it slips
  (a brake closing on a moving shaft slips until the shaft stops);
* locked -> slipping (breakaway): after a period whose lock torque (``qfrc_constraint`` at
  the elbow after the period's last substep) exceeds the holding torque.  That period is
  stepped again from its start with the brake slipping (the owner's :class:`Stepper`
  restores the state), so the brake never holds more than its rating;
* slipping -> locked: after a period that ends with the slip rate below the re-lock rate
  and either not rising or held by the friction (below T_k: the surfaces stick); the lock
  angle is the elbow angle then;
* a release command (after latency) frees the elbow from either state;
* where ``blocked`` is set (the ``brake_no_engage`` fault, ``twin.rig.faults``) engage
  commands are lost.

The ideal configuration has an infinite holding torque and re-lock rate: it never slips.
The per-period check costs a few array operations while a brake is engaged and one
attribute test otherwise; per-variant Python work happens only at transitions.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.plant.arm import Arm, Joint
from twin.plant.config import PlantConfig
from twin.plant.mjcf import Handles
from twin.rig.timing import TIME_EPS

Bools = NDArray[np.bool_]
#: The state a physics step advances (the rest of the state is the step's inputs).
STEPPED_STATE = int(mujoco.mjtState.mjSTATE_FULLPHYSICS | mujoco.mjtState.mjSTATE_WARMSTART)


def _bools(value: ArrayLike, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as a bool array of ``shape``.

    Itself when it already is one (a controller's per-sample command: no numpy call), else
    broadcast (``np.broadcast_to`` costs about 4.5 us, once per sample on the hot path).
    """
    if type(value) is np.ndarray and value.dtype == np.bool_ and value.shape == shape:
        return value
    return np.broadcast_to(np.asarray(value, dtype=bool), shape)


class Stepper(Protocol):
    """How the owner of the simulation repeats a control period (after a breakaway)."""

    def save(self) -> None:
        """Saves the state the next period starts from (its inputs may still change)."""

    def redo(self, ids: NDArray[np.intp], t: float) -> None:
        """Restores the saved state of variants ``ids`` and steps period ``t`` [s] again."""


#: A slipping brake's friction below this fraction of the kinetic torque is sticking (the
#: solver returns exactly the kinetic torque while sliding; seen to the last bit).
STUCK = 1.0 - 1e-6
#: Called with (time [s], variant, event kind, detail) for switches, slips and re-locks.
EventSink = Callable[[float, int, str, str], None]


class Brake:
    """Brake state machines of a batch.

    Args:
        configs: B plant configs (latencies, holding torque, kinetic ratio, re-lock rate).
        models: One model per variant (``eq_data`` receives the lock angles,
            ``dof_frictionloss`` the kinetic torque while slipping).
        qpos: The batch's live (B, nq) positions.
        qvel: The batch's live (B, nv) velocities.
        eq_active: The batch's live (B, neq) equality switches.
        constraint: The batch's live (B, nv) ``qfrc_constraint``.
        joint: The braked joint's description.
        address: The joint's (qpos address, dof address) and the brake's equality id.
        models_changed: Called after models were written (the batch re-reads them).
        engaged: Optional (B,) bool buffer holding the brake states (engaged = applied,
            locked or slipping).
        slipped: Optional (B,) bool buffer, set after each period to whether the brake
            slipped during it.

    Attributes:
        holding: (B,) static holding torque [N m], read at every check: a run-time change
            (e.g. a fault) takes effect at once; :meth:`set_holding` also updates the
            kinetic torque of a slip in progress.
        stepper: Repeats a period after a breakaway (None: the breakaway period keeps the
            lock torque it had; the owner should set one).
        on_event: Receives the switch (engage, release), slip and re-lock events.
    """

    def __init__(
        self,
        configs: Sequence[PlantConfig],
        models: Sequence[mujoco.MjModel],
        qpos: np.ndarray,
        qvel: np.ndarray,
        eq_active: np.ndarray,
        constraint: np.ndarray,
        joint: Joint,
        address: tuple[int, int, int],
        models_changed: Callable[[], None] = lambda: None,
        *,
        engaged: Bools | None = None,
        slipped: Bools | None = None,
    ) -> None:
        size = len(models)
        self.models, self.qpos, self.eq_active = models, qpos, eq_active
        self.joint = joint
        self._qpos_i, self._dof, self._eq = address
        self.period = configs[0].period
        self.latency = np.array(
            [[c.release_latency(joint), c.engage_latency(joint)] for c in configs], float
        )
        self.holding = np.array([c.holding_torque(joint) for c in configs], dtype=float)
        self.ratio = np.array([c.of("brake_kinetic_ratio", joint) for c in configs], dtype=float)
        self.relock = np.array([c.relock_rate for c in configs], dtype=float)
        self.models_changed = models_changed
        self.stepper: Stepper | None = None
        self.on_event: EventSink | None = None
        self.commanded = np.zeros(size, dtype=bool)
        self.engaged = np.zeros(size, dtype=bool) if engaged is None else engaged
        self.slipping = np.zeros(size, dtype=bool)
        self.slipped = np.zeros(size, dtype=bool) if slipped is None else slipped
        self.pending_at = np.full(size, np.inf)
        self.next_due = np.inf  # earliest pending time: the common no-op case is one compare
        self.any_locked = self.any_slipping = self._any_slipped = False
        self._torque_live = True  # the torque output may be nonzero: write it (once more)
        self._rows = np.arange(size)
        self.blocked: Bools | None = None  # where True engaging has no effect (a fault)
        self._qd, self._torque = qvel[:, self._dof], constraint[:, self._dof]
        self._rate, self._prev = np.zeros(size), np.zeros(size)
        self._over, self._ok = np.zeros(size, dtype=bool), np.zeros(size, dtype=bool)
        self._slip_start = np.zeros((size, 2))  # time [s] and elbow angle [rad]
        self._deferred: list[tuple[float, int, str, str]] = []

    def set(self, engaged: ArrayLike) -> None:
        """Sets the brakes immediately (no latency), e.g. for the initial state."""
        want = np.broadcast_to(np.asarray(engaged, dtype=bool), self.engaged.shape)
        self.commanded[:] = want
        self.pending_at[:] = np.inf
        self.next_due = np.inf
        self._release(np.ones_like(want))
        self._engage(0.0, want)
        np.copyto(self.slipped, self.slipping)
        self._any_slipped = self.any_slipping
        self._save()

    def command(self, t: float, engage: ArrayLike) -> None:
        """Requests engage (True) or release (False) at time ``t`` [s], per variant (B,)."""
        engage = _bools(engage, self.commanded.shape)
        if engage.tobytes() == self.commanded.tobytes():  # the common case: as commanded
            return
        changed = engage != self.commanded
        if self.blocked is not None:  # an engage command of a blocked brake is lost
            changed &= ~(engage & self.blocked)
        if changed.any():
            self.commanded[changed] = engage[changed]
            lat = self.latency[self._rows[changed], engage[changed].astype(int)]
            self.pending_at[changed] = t + lat
            self.next_due = float(self.pending_at.min())

    def update(self, t: float) -> Bools | None:
        """Applies due commands at sample time ``t``; returns the mask that switched, if any.

        Each switch is reported to ``on_event`` (``brake_engage`` / ``brake_release``, with
        the elbow angle), the only place brake switches are reported.
        """
        if t + TIME_EPS < self.next_due:
            return None
        due = self.pending_at <= t + TIME_EPS
        if not due.any():
            return None
        self.pending_at[due] = np.inf
        self.next_due = float(self.pending_at.min())
        switch = due & (self.commanded != self.engaged)
        if self.blocked is not None:  # a pending engage falling due while blocked is lost
            lost = switch & self.commanded & self.blocked
            self.commanded[lost] = False
            switch &= ~lost
        if not switch.any():
            return None
        self._release(switch & ~self.commanded)
        self._engage(t, switch & self.commanded)
        self._save()  # the state this period starts from, for a breakaway in it
        for i in np.flatnonzero(switch):  # before the slips of these engages (deferred)
            kind = "brake_engage" if self.engaged[i] else "brake_release"
            self._event(t, int(i), kind, f"{joint_at(self, i)} rad")
        return switch

    def after_period(self, t: float, torque: np.ndarray) -> None:
        """After the period that started at ``t`` [s]: its brake torque, breakaway, re-lock.

        Args:
            t: Start time of the period just stepped [s].
            torque: (B,) output: the brake torque on the elbow at the period's last
                substep [N m] (0 where released).
        """
        if self.any_locked or self.any_slipping or self._torque_live:
            np.multiply(self._torque, self.engaged, out=torque)  # else it is 0 already
            self._torque_live = self.any_locked or self.any_slipping
        if self._deferred:
            self._flush()
        if self.any_locked:
            np.greater(np.abs(torque, out=self._rate), self.holding, out=self._over)
            if self._over.any():
                self._breakaway(t, torque)
        if self.any_slipping or self._any_slipped:
            np.copyto(self.slipped, self.slipping)
            self._any_slipped = self.any_slipping
        if self.any_slipping:
            self._check_slip(t, torque)
        if self.any_locked:
            self._save()

    def set_holding(self, holding: ArrayLike) -> None:
        """Sets the (B,) holding torques [N m]; a slip in progress gets the new kinetic torque."""
        self.holding[:] = np.broadcast_to(np.asarray(holding, dtype=float), self.holding.shape)
        if self.any_slipping:
            self._set_friction(self.slipping)

    # --- transitions (per-variant work, only at events) ---

    def _engage(self, t: float, which: Bools) -> None:
        """Engages ``which``: lock below the re-lock rate, else slip."""
        if not which.any():
            return
        rate = np.abs(self._qd)
        slow = which & (rate < self.relock)
        self.engaged[which] = True
        self._lock(slow)
        fast = which & ~slow
        if fast.any():
            self._slip(t, fast)
            for i in np.flatnonzero(fast):  # reported after the engage event
                detail = f"engaged at {self._qd[i]:.4f} rad/s (re-lock rate {self.relock[i]:g})"
                self._deferred.append((t, int(i), "brake_slip", detail))
        self._prev[which] = rate[which]
        self._flags()

    def _release(self, which: Bools) -> None:
        if not which.any():
            return
        friction = which & self.slipping
        self.eq_active[which, self._eq] = False
        self.engaged[which] = False
        self.slipping[which] = False
        if friction.any():
            self._set_friction(friction)
        self._flags()

    def _lock(self, which: Bools) -> None:
        """Locks ``which`` at the current elbow angles (equality on, friction off)."""
        if not which.any():
            return
        eq, at = self._eq, self._qpos_i
        friction = which & self.slipping
        for i in np.flatnonzero(which):
            m = self.models[i]
            m.eq_data[eq, 0] = self.qpos[i, at] - m.qpos0[at]
        self.slipping[which] = False
        if friction.any():
            self._set_friction(friction, notify=False)
        self.models_changed()
        self.eq_active[which, eq] = True
        self._flags()

    def _slip(self, t: float, which: Bools) -> None:
        """Lets ``which`` slip against the kinetic torque (equality off, friction on)."""
        self.eq_active[which, self._eq] = False
        self.slipping[which] = True
        self._slip_start[which, 0] = t
        self._slip_start[which, 1] = self.qpos[which, self._qpos_i]
        self._set_friction(which)
        self._flags()

    def _set_friction(self, which: Bools, *, notify: bool = True) -> None:
        """Elbow frictionloss of ``which``: the kinetic torque while slipping, else 0."""
        for i in np.flatnonzero(which):
            kinetic = self.ratio[i] * self.holding[i] if self.slipping[i] else 0.0
            self.models[i].dof_frictionloss[self._dof] = kinetic
        if notify:
            self.models_changed()

    def _breakaway(self, t: float, torque: np.ndarray) -> None:
        """Locked variants whose lock torque exceeded the rating slip; the period is redone."""
        over = self._over & self.engaged & ~self.slipping
        if not over.any():
            return
        ids = np.flatnonzero(over)
        for i in ids:
            detail = f"lock torque {torque[i]:.3f} N m > holding {self.holding[i]:.3f} N m"
            self._event(t, int(i), "brake_slip", detail)
        self._slip(t, over)
        self._prev[over] = -np.inf  # from rest: it must slow down (or stick) to re-lock
        if self.stepper is not None:
            self.stepper.redo(ids, t)
            torque[ids] = self._torque[ids]

    def _check_slip(self, t: float, torque: np.ndarray) -> None:
        """Slipping variants whose slip rate fell below the re-lock rate lock again.

        Below the rate, a slip re-locks if it is not speeding up, or if the friction is
        below the kinetic torque (MuJoCo's friction constraint is holding: the surfaces
        stick, and a creep that a slowly rising load speeds up must not keep it slipping).
        """
        rate = np.abs(self._qd, out=self._rate)
        ok = np.less(rate, self.relock, out=self._ok)
        stuck = np.abs(torque) < STUCK * self.ratio * self.holding
        ok &= (rate <= self._prev) | stuck
        ok &= self.slipping
        np.copyto(self._prev, rate)
        if not ok.any():
            return
        t_end = t + self.period
        for i in np.flatnonzero(ok):
            t0, q0 = self._slip_start[i]
            slip = np.degrees(self.qpos[i, self._qpos_i] - q0)
            detail = f"{joint_at(self, i)} rad after {slip:.4f} deg of slip in {t_end - t0:.6f} s"
            self._event(t_end, int(i), "brake_hold", detail)
        self._lock(ok)

    # --- helpers ---

    def _flags(self) -> None:
        self.any_slipping = bool(self.slipping.any())
        self.any_locked = bool((self.engaged & ~self.slipping).any())

    def _save(self) -> None:
        if self.stepper is not None and self.any_locked:
            self.stepper.save()

    def _event(self, t: float, i: int, kind: str, detail: str) -> None:
        if self.on_event is not None:
            self.on_event(t, i, kind, detail)

    def _flush(self) -> None:
        for event in self._deferred:
            self._event(*event)
        self._deferred.clear()


def joint_at(brake: Brake, i: int) -> str:
    """``<joint> at <angle>`` of variant i, the start of a brake event's detail."""
    return f"{brake.joint.name} at {brake.qpos[i, brake._qpos_i]:.6f}"


class _Shared:
    """An attribute every brake of :class:`Brakes` holds alike.

    Set on each brake; read from the first (None without brakes).
    """

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, obj: Brakes, owner: type | None = None) -> object:
        return getattr(obj.units[0], self.name) if obj.units else None

    def __set__(self, obj: Brakes, value: object) -> None:
        for unit in obj.units:
            setattr(unit, self.name, value)


class Brakes:
    """The brakes of an arm's braked passive joints (``Arm.brake_index``), one :class:`Brake` each.

    Each brake is its own state machine on its own (B,) rows of the (nb, B) buffers; a
    command or state is (nb, B), or (B,) for every brake alike.  After a period the brakes
    check their ratings in joint order; a breakaway repeats the period for its variants,
    and the brakes after it check the repeated period (docs/arms.md).

    Args:
        configs, models, qpos, qvel, eq_active, constraint, models_changed: As
            :class:`Brake`'s.
        handles: The arm's resolved names.
        arm: The description.
        engaged: (nb, B) bool buffer of the brake states.
        slipped: (nb, B) bool buffer of the slip flags.
        torque: (nb, B) buffer of the brakes' torques after each period [N m] (written by
            :meth:`after_period`).
    """

    def __init__(
        self,
        configs: Sequence[PlantConfig],
        models: Sequence[mujoco.MjModel],
        qpos: np.ndarray,
        qvel: np.ndarray,
        eq_active: np.ndarray,
        constraint: np.ndarray,
        handles: Handles,
        arm: Arm,
        models_changed: Callable[[], None],
        *,
        engaged: Bools,
        slipped: Bools,
        torque: np.ndarray,
    ) -> None:
        self.engaged = engaged
        self.units = [
            Brake(
                configs,
                models,
                qpos,
                qvel,
                eq_active,
                constraint,
                arm.joints[j],
                (handles.qpos[j], handles.dof[j], handles.brakes[k]),
                models_changed,
                engaged=engaged[k],
                slipped=slipped[k],
            )
            for k, j in enumerate(arm.brake_index)
        ]
        self.one = self.units[0] if len(self.units) == 1 else None
        self._torque_rows = list(zip(self.units, torque, strict=True))  # views, made once

    #: Repeats a period after a breakaway; receives every brake's events (each brake's own).
    stepper = _Shared()
    on_event = _Shared()

    @property
    def blocked(self) -> Bools | None:
        """(nb, B) where True the brake does not engage (``brake_no_engage``), or None."""
        if not self.units or self.units[0].blocked is None:
            return None
        return np.array([u.blocked for u in self.units])

    @blocked.setter
    def blocked(self, value: Bools | None) -> None:
        rows = [None] * len(self.units) if value is None else list(value)
        for unit, row in zip(self.units, rows, strict=True):
            unit.blocked = row

    @property
    def holding(self) -> np.ndarray:
        """(nb, B) static holding torques [N m] (a copy)."""
        return np.array([u.holding for u in self.units]).reshape(len(self.units), -1)

    @property
    def any_locked(self) -> bool:
        """Some brake of some variant is locked."""
        return any(u.any_locked for u in self.units)

    def set(self, engaged: ArrayLike) -> None:
        """Sets the brakes immediately (no latency): (nb, B) or (B,) for all."""
        want = np.broadcast_to(np.asarray(engaged, dtype=bool), self.engaged.shape)
        for unit, row in zip(self.units, want, strict=True):
            unit.set(row)

    def command(self, t: float, engage: ArrayLike) -> None:
        """Requests engage (True) or release (False) at ``t`` [s]: (nb, B) or (B,) for all."""
        if self.one is not None:  # (B,), or its (1, B) row
            want = np.asarray(engage)
            self.one.command(t, want[0] if want.ndim == 2 else want)
            return
        want = _bools(engage, self.engaged.shape)
        for unit, row in zip(self.units, want, strict=True):
            unit.command(t, row)

    def update(self, t: float) -> None:
        """Applies due commands at sample time ``t`` (each brake reports its switches)."""
        for unit in self.units:
            unit.update(t)

    def after_period(self, t: float) -> None:
        """After the period that started at ``t`` [s]: each brake's torque, rating and slip.

        Each brake writes its row of the ``torque`` buffer.
        """
        for unit, row in self._torque_rows:
            unit.after_period(t, row)

    def set_holding(self, holding: ArrayLike) -> None:
        """Sets the (nb, B) holding torques [N m] ((B,): every brake alike)."""
        want = np.broadcast_to(np.asarray(holding, dtype=float), self.engaged.shape)
        for unit, row in zip(self.units, want, strict=True):
            unit.set_holding(row)
