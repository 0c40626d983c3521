"""The Sec IV simulation uncertainty, eqs. (41)-(42), realized in MuJoCo.

The paper's plant is q'' = (1 + a_f sin w t) f + (1 + a_b sin w t) b u with a_f = 0.5,
a_b = 0.2, w = 6 pi rad/s.  The uncertainty is matched to the input, so applying at the
shoulder the extra torque

    tau_d = a_b sin(w t) u + a_f sin(w t) f / b

on top of the motor's u gives exactly q'' = f + b (u + tau_d) = the paper's q'', while z
still obeys eq. (38) (the elbow torque is zero).  f and b are those of the true plant
(payload included).  tau_d is computed from the state at each 2.9 kHz sample and held over
the period, like the motor torque.  It acts only while the brake is released (f and b
describe the free elbow).

Near the elbow's singularity (H21 = 0, abs(q) = 120.8 deg) b -> 0 and f / b grows without
bound: realizing a 50 % change of f through the shoulder would take an unbounded torque.
The rig's drive cannot apply more than its rated torque, so the twin caps abs(tau_d) at a
physical bound (``PlantConfig.uncertainty_cap``, default the motor's rated joint torque,
229.585 N m) with :func:`cap_torque` and counts the capped samples.  Inside the paper's
envelope (eq. (45) for 4 s) abs(tau_d) stays below 2 N m and the cap never binds.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.kernel import kernel
from twin.plant import chain
from twin.plant.arm import Arm
from twin.plant.config import SCALES, PlantConfig
from twin.plant.dynamics import flat_inputs, reduced, torque_per_b1
from twin.plant.params import ArmParams

Array = NDArray[np.float64]


@kernel
def uncertainty_into(
    arm: Array,
    t: Array,
    omega: Array,
    amp: Array,
    state: tuple,
    engaged: NDArray[np.bool_],
    cap: Array,
    out: Array,
) -> bool:
    """tau_d = sin(w t) (amp_b u + amp_f f / b) per variant into ``out`` [N m].

    Zero where the brake is engaged (f and b describe the free elbow).

    Args:
        arm: (3, B) true arm rows (``twin.plant.dynamics.arm_rows``).
        t: Time [s], (B,).
        omega: w [rad/s], (B,).
        amp: (2, B) rows: the amplitudes on f and on b.
        state: (q [rad], z' [rad/s], q' [rad/s], u [N m] the motor torque at the joint),
            each (B,).
        engaged: (B,) the brake is engaged.
        cap: (B,) bound on |tau_d| [N m] (:func:`cap_torque` applies it).
        out: (B,) written.

    Returns:
        Every tau_d is finite and within its cap (else the caller repairs them).
    """
    q, zd, qd, u = state
    within = True
    for i in range(out.shape[0]):
        s = math.sin(omega[i] * t[i])
        term = amp[0, i] * torque_per_b1(arm[0, i], arm[1, i], arm[2, i], q[i], zd[i], qd[i])
        term += amp[1, i] * u[i]  # amp_b u + amp_f f / b: addition commutes exactly
        tau = 0.0 if engaged[i] else s * term
        out[i] = tau
        within = within and abs(tau) <= cap[i]
    return within


def uncertainty_torque(
    p: ArmParams,
    t: ArrayLike,
    q: ArrayLike,
    zd: ArrayLike,
    qd: ArrayLike,
    u: ArrayLike,
    amp_f: ArrayLike,
    amp_b: ArrayLike,
    freq_hz: ArrayLike,
) -> np.ndarray:
    """tau_d [N m] that turns the true plant into eqs. (41)-(42) at time ``t`` [s].

    Every argument broadcasts (shape (B,) for a batch; ``p`` may be stacked); the result
    has the broadcast shape.  Where H21 = 0 the term f / b is infinite and tau_d is
    returned as 0 (the elbow cannot be steered there; the plant then runs without the
    uncertainty).  The rig evaluates the same kernel, :func:`uncertainty_into`, per sample.

    Args:
        p: True arm parameters.
        t: Time [s].
        q: Passive angle [rad].
        zd: Active rate [rad/s].
        qd: Passive rate [rad/s].
        u: Motor torque at the joint [N m].
        amp_f: Amplitude on f.
        amp_b: Amplitude on b.
        freq_hz: Frequency of the sine [Hz].
    """
    w = (2.0 * np.pi) * np.asarray(freq_hz, dtype=float)
    shape, arm, (t1, w1, af, ab, q1, zd1, qd1, u1) = flat_inputs(
        p, t, w, amp_f, amp_b, q, zd, qd, u
    )
    tau, free, no_cap = np.empty(t1.size), np.zeros(t1.size, bool), np.full(t1.size, np.inf)
    uncertainty_into(arm, t1, w1, np.array([af, ab]), (q1, zd1, qd1, u1), free, no_cap, tau)
    tau[~np.isfinite(tau)] = 0.0  # only at H21 = 0 exactly
    return tau.reshape(shape)[()]


def cap_torque(tau: np.ndarray, cap: np.ndarray, capped: np.ndarray) -> None:
    """Clips ``tau`` (B,) [N m] in place to +-``cap`` (B,) [N m]; counts clipped samples.

    The common case (nothing beyond the cap) costs two array operations.

    Args:
        tau: Disturbance torques, (B,), changed in place.
        cap: Bounds [N m], (B,), > 0.
        capped: Per-variant counts of clipped samples, (B,) integers, incremented in place.
    """
    over = np.abs(tau) > cap
    if over.any():
        capped += over
        np.clip(tau, -cap, cap, out=tau)


def uncertain_reduced(
    p: ArmParams,
    t: np.ndarray,
    q: np.ndarray,
    zd: np.ndarray,
    qd: np.ndarray,
    amp_f: float = 0.5,
    amp_b: float = 0.2,
    freq_hz: float = 3.0,
) -> tuple[np.ndarray, np.ndarray]:
    """(f_u, b_u) of eqs. (41)-(42), batched: the reference the twin is tested against."""
    f, b = reduced(p, q, zd, qd)
    s = np.sin(2.0 * np.pi * freq_hz * np.asarray(t))
    return (1.0 + amp_f * s) * f, (1.0 + amp_b * s) * b


def plant_arm(arm: Arm, config: PlantConfig) -> Arm:
    """The description with the config's link factors applied: the true plant's links.

    The factors scale a link's mass, its inertia about its centre of mass and the centre's
    distance from the joint, as ``twin.plant.mjcf.build_model`` scales the MJCF's bodies
    (tip masses and the payload are bodies of their own, unscaled).
    """
    links = tuple(
        dataclasses.replace(
            link,
            mass=link.mass * config.link_factor(i + 1, "mass"),
            inertia=link.inertia * config.link_factor(i + 1, "inertia"),
            com=link.com * config.link_factor(i + 1, "com"),
        )
        for i, link in enumerate(arm.links)
    )
    return dataclasses.replace(arm, links=links)


class ChainDisturbance:
    """The Sec IV uncertainty on any arm: eqs. (41)-(42) on the reduced dynamics of eq. (10).

    With the passive joints free, q'' = f + b u (``twin.plant.chain.reduced``: q = [q_act;
    q_pas], u the motors' torques in eq. (2)'s order [z; q_act], b r x r).  The paper's
    uncertain plant q'' = (1 + a_f sin w t) f + (1 + a_b sin w t) b u is matched to the
    input, so the motors' extra torque

        tau_d = sin(w t) (a_b u + a_f b^-1 f)

    gives it exactly: f + b (u + tau_d).  On the paper's arm (r = 1, b = 1 / H~) this is the
    two-link formula of :func:`uncertainty_into`.  It acts only while every brake is
    released (f and b describe the free passive joints).  Where b is singular (H21 singular:
    the passive joints cannot be steered in some direction) b^-1 f is unbounded; each
    motor's tau_d is capped at its bound and the capped samples counted, as on the paper's
    arm.  f and b are the true plant's (payload and link factors included, numpy per
    sample: this arm-general path is not a compiled kernel).

    Args:
        configs: B plant configs (``uncertainty_f``, ``uncertainty_b``, ``uncertainty_hz``,
            the payload, the link factors).
        arm: The description.
        cap: (r, B) bounds on each motor's |tau_d| [N m].
    """

    def __init__(self, configs: Sequence[PlantConfig], arm: Arm, cap: np.ndarray) -> None:
        on = np.array([c.uncertainty for c in configs])
        self.amp_f = np.array([c.uncertainty_f for c in configs]) * on
        self.amp_b = np.array([c.uncertainty_b for c in configs]) * on
        self.omega = (2.0 * np.pi) * np.array([c.uncertainty_hz for c in configs])
        self.payload = np.array([c.payload_mass for c in configs])
        self.cap = cap
        motors = list(arm.motor_index)
        self.order = np.array([motors.index(i) for i in (*arm.steer_index, *arm.act_index)])
        groups: dict[tuple, list[int]] = {}
        for i, c in enumerate(configs):
            groups.setdefault((c.link_scales, *(getattr(c, s) for s in SCALES)), []).append(i)
        self.groups = [(plant_arm(arm, configs[ids[0]]), np.array(ids)) for ids in groups.values()]

    def torque(
        self, t: float, true: np.ndarray, u: np.ndarray, engaged: np.ndarray, out: np.ndarray
    ) -> np.ndarray:
        """tau_d at time ``t`` [s] into ``out`` (r, B) [N m], motors in joint order.

        Args:
            t: Sample time [s].
            true: (2n, B) true angles, then rates.
            u: (r, B) the motors' applied torques [N m], joint order.
            engaged: (nb, B) the brakes' states.
            out: (r, B), written (0 where a brake is engaged).

        Returns:
            (B,) bool: some motor's tau_d was not finite or beyond its cap.
        """
        n = true.shape[0] // 2
        s = np.sin(self.omega * t)
        for arm, ids in self.groups:
            f, b = chain.reduced(arm, true[:n, ids].T, true[n:, ids].T, self.payload[ids])
            with np.errstate(all="ignore"):
                try:
                    x = np.linalg.solve(b, f[..., None])[..., 0]  # b^-1 f, (k, r)
                except np.linalg.LinAlgError:  # b singular for some variant: inf there
                    x = np.stack([_solve(bi, fi) for bi, fi in zip(b, f, strict=True)])
            mine = u[self.order][:, ids].T  # (k, r) in eq. (2)'s order
            tau = s[ids, None] * (self.amp_b[ids, None] * mine + self.amp_f[ids, None] * x)
            out[self.order[:, None], ids[None, :]] = tau.T
        if engaged.size:
            out[:, engaged.any(axis=0)] = 0.0
        bad = ~np.isfinite(out) | (np.abs(out) > self.cap)
        return bad.any(axis=0)


def _solve(b: np.ndarray, f: np.ndarray) -> np.ndarray:
    """b^-1 f of one variant; inf where b is singular."""
    try:
        return np.linalg.solve(b, f)
    except np.linalg.LinAlgError:
        return np.full_like(f, np.inf)
