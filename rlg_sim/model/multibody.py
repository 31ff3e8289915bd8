"""The gear as one multibody system: base and legs coupled (issue 14, `base.dynamics`).

The paper's point-mass model (rlg_sim.model.plant) puts the whole mass at the base's centre: the
legs feel the base's motion, but their own motion never pushes back on it. Here base and
legs are one planar system with the generalised coordinates

    Q = (x, y, roll, q_L1, q_L2, q_R1, q_R2)

(the base's centre in the world [m], its roll [rad] clockwise positive, each leg's hip and
knee angles [rad] in eq. 7-8's convention; frames, mirror and signs as in rlg_sim.model.plant).

Masses
- The legs' point masses of Section II-A: m1 at each knee, m2 at each foot, where eq. 7-8
  put them (rlg_sim.model.leg.foot_point).
- The base body keeps the rest, at the base's centre: mass m_b = m - 2 (m1 + m2) and roll
  inertia I_b = I - sum_k m_k |r_k|^2, r_k the legs' point masses from the base's centre at
  the descent posture. So at the descent posture the gear's total mass and its inertia about
  the base's centre are the file's m and I (as bench/bench_vs_mujoco.py's MJCF splits them);
  the system's CoM is then about 2 cm below the hips and moves with the legs. PlantState's
  pos, vel and acc stay the base's centre (the base body's CoM), roll the base's.

Derivation (Lagrange with point masses; complex numbers x + i y as in rlg_sim.model.plant)
- A point k of leg l sits at X_k = P + r_k with r_k = (hip_l + mirror_l(p_k)) e^{-i roll},
  p_k its hip-frame position (knee L1 e^{-i q1}, foot that plus L2 e^{-i (q1 + q2)}) and
  mirror_l(z) = s_l Re z + i Im z (s = +1 left, -1 right).
- Its velocity is linear in Q': X_k' = sum_j J_kj Q'_j with the complex Jacobian columns
  J_kx = 1, J_ky = i, J_k,roll = -i r_k, J_k,qj = mirror_l(dp_k/dq_j) e^{-i roll}, where
  dp/dq1 = -i p (hip to point) and dp_foot/dq2 = -i k2 (knee to foot); zero for the other leg.
- Kinetic energy T = 1/2 m_b |P'|^2 + 1/2 I_b roll'^2 + sum_k 1/2 m_k |X_k'|^2 = 1/2 Q'^T M Q'
  with M_ij = diag(m_b, m_b, I_b, 0, 0, 0, 0) + sum_k m_k Re(conj(J_ki) J_kj) (plus the motor
  armature on the joints' diagonal). Blocks: base-base [[m, 0, sum m_k Im r_k],
  [0, m, -sum m_k Re r_k], [., ., I_b + sum m_k |r_k|^2]] (m the total), leg-leg the leg's own
  M of rlg_sim.model.leg (a mirror and a rotation keep inner products), base-leg the mass-weighted
  Jacobian columns, leg-other-leg zero.
- For point masses d/dt(dT/dQ') - dT/dQ = sum_k m_k J_k^T X_k'', so the Euler-Lagrange
  equations are M Q'' = sum_k J_k^T (F_k - m_k a_k) + Q_base + tau, where a_k is the point's
  acceleration at Q'' = 0, the velocity-product (Coriolis and centripetal) part:
      a_k = -roll'^2 r_k - 2 i roll' v_k + mirror_l(p_k'') e^{-i roll},
  v_k = mirror_l(p_k') e^{-i roll} the velocity relative to the base,
  p_knee'' = -q1'^2 p_knee, p_foot'' = -q1'^2 p_knee - (q1' + q2')^2 k2 (at Q'' = 0).
  F_k is the point's applied force: m_k g_vec, plus the ground's force at the feet.
  Generalised forces of a force F at a point: Re(conj(J_kj) F), i.e. (Re F, Im F,
  -Im(conj(r_k) F), the joints' J^T F).
- Q_base: the base body's weight (0, -m_b g, 0), the thrust (0, thrust, 0) and the wind's
  force (F_w, 0, 0) at the base's centre, the wind's clockwise moment (0, 0, M_w).
- tau: the joint servos, tau_j = clip(u_j - D_j Q''_j, -tmax, tmax), implicit in the step as
  in rlg_sim.model.plant.servo_solve; solved with the torque limit's active set over all four
  joints (servo_solve4).

The linear solve uses the structure: the legs couple only through the base, so M is a 3 x 3
base block and two 2 x 2 leg blocks; each leg is eliminated into the base's 3 x 3 Schur
complement (its articulated inertia), the base solved, then each leg. In scalars, without
temporary arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from rlg_sim.model.leg import foot_point
from rlg_sim.model.plant_arrays import MIRROR, ModelConstants

#: Relative tolerance of the torque limit test (rounding of a torque exactly at the limit).
_LIMIT_TOL = 1e-12
#: Active-set iterations before servo_solve4 falls back to trying every set (see there).
_MAX_ITER = 12


# -- the kinematics of the masses (for the tests, figures and the CoM) -----------------------
def mass_points(q: NDArray, qd: NDArray, pos: NDArray, vel: NDArray, roll: NDArray,
                roll_rate: NDArray, model: ModelConstants
                ) -> tuple[NDArray, NDArray, NDArray]:
    """World positions and velocities of the gear's masses, and the masses.

    q, qd: joint angles [rad] and rates [rad/s], (B, 2, 2); pos, vel: the base's centre
    [m], [m/s], complex (B,); roll [rad], roll_rate [rad/s], (B,); model: the plant's
    ModelConstants. Returns (positions [m], velocities [m/s]) complex (B, 5) in the order
    (base body, left knee, left foot, right knee, right foot), and masses [kg] (5,): the
    base body's is model.body_mass (the multibody split; the point-mass model's base
    carries model.mass, legs included, and its legs' masses are not separate bodies).
    """
    q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
    pos, vel = np.asarray(pos, dtype=complex), np.asarray(vel, dtype=complex)
    roll, roll_rate = np.asarray(roll, dtype=float), np.asarray(roll_rate, dtype=float)
    b = q.shape[0]
    x = np.empty((b, 5), dtype=complex)
    v = np.empty((b, 5), dtype=complex)
    x[:, 0], v[:, 0] = pos, vel
    rot = np.exp(-1j * roll)
    for leg in range(2):
        s = MIRROR[leg]
        q1, q2, w1, w2 = q[:, leg, 0], q[:, leg, 1], qd[:, leg, 0], qd[:, leg, 1]
        knee = model.L1 * np.exp(-1j * q1)
        k2 = model.L2 * np.exp(-1j * (q1 + q2))
        for k, (p, dp) in enumerate(((knee, -1j * knee * w1),
                                     (knee + k2, -1j * ((knee + k2) * w1 + k2 * w2)))):
            r = (model.hip[leg] + (s * p.real + 1j * p.imag)) * rot
            x[:, 1 + 2 * leg + k] = pos + r
            v[:, 1 + 2 * leg + k] = vel - 1j * roll_rate * r + (s * dp.real + 1j * dp.imag) * rot
    masses = np.array([model.body_mass, model.m1, model.m2, model.m1, model.m2])
    return x, v, masses


def centre_of_mass(q: NDArray, pos: NDArray, roll: NDArray, model: ModelConstants) -> NDArray:
    """The multibody gear's CoM [m], complex (B,), for joint angles q (B, 2, 2) [rad], the
    base's centre pos (complex (B,)) and roll (B,) [rad]; model: ModelConstants."""
    zeros = np.zeros(np.shape(roll))
    x, _, m = mass_points(q, np.zeros(np.shape(q)), pos, zeros * 0j, roll, zeros, model)
    return x @ m / m.sum()


# -- compiled kernels: scalar code, one batch entry at a time ----------------------------------
@njit(cache=True, inline="always")
def _mirror(z, s):  # pragma: no cover - compiled
    """A hip-frame vector in the base frame (s = +1 left leg, -1 right)."""
    return complex(s * z.real, z.imag)


@njit(cache=True, inline="always")
def leg_terms(m1, m2, Ma, Mc, Md, Me, g, hip, mirror, fl, kl, e2, w1, w2, rot, rate,
              force):  # pragma: no cover - compiled
    """One leg's share of M and of the generalised forces (module docstring's derivation).

    m1, m2 [kg]; Ma, Mc, Md, Me [kg m^2]: the leg's mass matrix constants (ModelConstants);
    g [m/s^2]; hip: the hip in the base frame (complex) [m]; mirror: +1 left, -1 right;
    fl, kl: hip-to-foot and knee-to-foot in the hip frame, e2 = e^{-i q2} (foot_point's);
    w1, w2: joint rates [rad/s]; rot = e^{-i roll}; rate: roll rate [rad/s]; force: the
    ground's force on the foot, world, complex [N].

    Returns 17 floats: (mx, my, mrr) = sum_k m_k (Re r_k, Im r_k, |r_k|^2) of its knee and
    foot (the base block's terms); the base-leg block (bx1, by1, bt1, bx2, by2, bt2), row
    x, y, roll and column hip, knee; the leg block (c11, c12, c22); the generalised forces
    on (x, y, roll, hip, knee) of gravity, the foot force and the velocity products.
    """
    knee = fl - kl  # hip to knee, hip frame
    rk = (hip + _mirror(knee, mirror)) * rot  # base's centre to knee, world
    rf = (hip + _mirror(fl, mirror)) * rot  # ... to foot
    jk1 = _mirror(-1j * knee, mirror) * rot  # d knee / d q1 (d / d q2 = 0)
    jf1 = _mirror(-1j * fl, mirror) * rot  # d foot / d q1
    jf2 = _mirror(-1j * kl, mirror) * rot  # d foot / d q2
    vk = jk1 * w1  # velocities relative to the base, world
    vf = jf1 * w1 + jf2 * w2
    w12 = w1 + w2
    # Accelerations at Q'' = 0: centripetal of the roll, Coriolis, the joints' centripetal.
    ak = -rate * rate * rk - 2j * rate * vk + _mirror(-w1 * w1 * knee, mirror) * rot
    af = (-rate * rate * rf - 2j * rate * vf
          + _mirror(-(w1 * w1 * knee + w12 * w12 * kl), mirror) * rot)
    gv = complex(0.0, -g)
    lk = m1 * (gv - ak)  # applied force less the velocity-product inertia, per point
    lf = force + m2 * (gv - af)
    total = lk + lf
    qt = -(rk.conjugate() * lk + rf.conjugate() * lf).imag
    q1 = (jk1.conjugate() * lk + jf1.conjugate() * lf).real
    q2 = (jf2.conjugate() * lf).real
    mx = m1 * rk.real + m2 * rf.real
    my = m1 * rk.imag + m2 * rf.imag
    mrr = m1 * (rk.real * rk.real + rk.imag * rk.imag) + m2 * (
        rf.real * rf.real + rf.imag * rf.imag)
    bx1 = m1 * jk1.real + m2 * jf1.real
    by1 = m1 * jk1.imag + m2 * jf1.imag
    bt1 = -(m1 * (rk.conjugate() * jk1).imag + m2 * (rf.conjugate() * jf1).imag)
    bx2 = m2 * jf2.real
    by2 = m2 * jf2.imag
    bt2 = -m2 * (rf.conjugate() * jf2).imag
    c2 = e2.real
    return (mx, my, mrr, bx1, by1, bt1, bx2, by2, bt2, Ma + 2.0 * Mc * c2, Md + Mc * c2, Me,
            total.real, total.imag, qt, q1, q2)


@njit(cache=True, inline="always")
def _eliminate(leg, d1, d2, r1, r2):  # pragma: no cover - compiled
    """One leg folded into the base: leg = (bx1, by1, bt1, bx2, by2, bt2, c11, c12, c22),
    the leg block C with diag(d1, d2) added, the leg's right-hand side (r1, r2). Returns
    B C^-1 B^T (xx, xy, xt, yy, yt, tt), B C^-1 r (x, y, t) and C^-1 (11, 12, 22)."""
    bx1, by1, bt1, bx2, by2, bt2, c11, c12, c22 = leg
    k11 = c11 + d1
    k22 = c22 + d2
    det = k11 * k22 - c12 * c12
    i11 = k22 / det
    i12 = -c12 / det
    i22 = k11 / det
    wx1 = bx1 * i11 + bx2 * i12
    wx2 = bx1 * i12 + bx2 * i22
    wy1 = by1 * i11 + by2 * i12
    wy2 = by1 * i12 + by2 * i22
    wt1 = bt1 * i11 + bt2 * i12
    wt2 = bt1 * i12 + bt2 * i22
    return (wx1 * bx1 + wx2 * bx2, wx1 * by1 + wx2 * by2, wx1 * bt1 + wx2 * bt2,
            wy1 * by1 + wy2 * by2, wy1 * bt1 + wy2 * bt2, wt1 * bt1 + wt2 * bt2,
            wx1 * r1 + wx2 * r2, wy1 * r1 + wy2 * r2, wt1 * r1 + wt2 * r2, i11, i12, i22)


@njit(cache=True, inline="always")
def _back(leg, inv, ax, ay, at, r1, r2):  # pragma: no cover - compiled
    """A leg's joint accelerations once the base's (ax, ay, at) are known."""
    bx1, by1, bt1, bx2, by2, bt2 = leg[0], leg[1], leg[2], leg[3], leg[4], leg[5]
    z1 = r1 - (bx1 * ax + by1 * ay + bt1 * at)
    z2 = r2 - (bx2 * ax + by2 * ay + bt2 * at)
    return inv[0] * z1 + inv[1] * z2, inv[1] * z1 + inv[2] * z2


@njit(cache=True)
def coupled_solve(base, leg0, leg1, r, d, v):  # pragma: no cover - compiled
    """Q'' of (M + diag(0, 0, 0, d)) Q'' = r + (0, 0, 0, v), in the structured form.

    base = (m, Mxt, Myt, Mtt): the base block [[m, 0, Mxt], [0, m, Myt], [Mxt, Myt, Mtt]];
    leg0, leg1: each leg's (bx1, by1, bt1, bx2, by2, bt2, c11, c12, c22) (leg_terms); r: the
    7 generalised forces; d, v: 4 each, per joint. Returns the 7 accelerations
    (x'' [m/s^2], y'', roll'' [rad/s^2], joints [rad/s^2]).
    """
    e0 = _eliminate(leg0, d[0], d[1], r[3] + v[0], r[4] + v[1])
    e1 = _eliminate(leg1, d[2], d[3], r[5] + v[2], r[6] + v[3])
    m, mxt, myt, mtt = base
    sxx = m - e0[0] - e1[0]
    sxy = -e0[1] - e1[1]
    sxt = mxt - e0[2] - e1[2]
    syy = m - e0[3] - e1[3]
    syt = myt - e0[4] - e1[4]
    stt = mtt - e0[5] - e1[5]
    gx = r[0] - e0[6] - e1[6]
    gy = r[1] - e0[7] - e1[7]
    gt = r[2] - e0[8] - e1[8]
    # The 3 x 3 Schur complement (symmetric positive definite) by its adjugate.
    c00 = syy * stt - syt * syt
    c01 = sxt * syt - sxy * stt
    c02 = sxy * syt - sxt * syy
    c11 = sxx * stt - sxt * sxt
    c12 = sxy * sxt - sxx * syt
    c22 = sxx * syy - sxy * sxy
    det = sxx * c00 + sxy * c01 + sxt * c02
    ax = (c00 * gx + c01 * gy + c02 * gt) / det
    ay = (c01 * gx + c11 * gy + c12 * gt) / det
    at = (c02 * gx + c12 * gy + c22 * gt) / det
    a1, a2 = _back(leg0, e0[9:], ax, ay, at, r[3] + v[0], r[4] + v[1])
    a3, a4 = _back(leg1, e1[9:], ax, ay, at, r[5] + v[2], r[6] + v[3])
    return ax, ay, at, a1, a2, a3, a4


@njit(cache=True, inline="always")
def _held_inputs(held, u, D):  # pragma: no cover - compiled
    """The solve's (d, v) per joint: free joints keep their servo's D and u, a joint held
    at the limit gets no implicit term and its held torque."""
    return ((D[0] if held[0] == 0.0 else 0.0, D[1] if held[1] == 0.0 else 0.0,
             D[2] if held[2] == 0.0 else 0.0, D[3] if held[3] == 0.0 else 0.0),
            (u[0] if held[0] == 0.0 else held[0], u[1] if held[1] == 0.0 else held[1],
             u[2] if held[2] == 0.0 else held[2], u[3] if held[3] == 0.0 else held[3]))


@njit(cache=True, inline="always")
def _with(t, j, x):  # pragma: no cover - compiled
    """The 4-tuple t with element j replaced by x."""
    return (x if j == 0 else t[0], x if j == 1 else t[1], x if j == 2 else t[2],
            x if j == 3 else t[3])


@njit(cache=True)
def _violation(a, held, u, D, tmax):  # pragma: no cover - compiled
    """How far a solution under `held` is from the servo law, and where.

    Returns (clamp_j, clamp_excess, release_j, release_margin): the free joint whose implicit
    torque u - D a exceeds the limit most (-1: none) and by how much [N m]; the held joint
    whose torque came back furthest inside the limit (-1: none) and by how much."""
    lim = tmax * (1.0 + _LIMIT_TOL)
    inner = tmax * (1.0 - _LIMIT_TOL)
    jc, excess, jr, margin = -1, 0.0, -1, 0.0
    for j in range(4):
        w = u[j] - D[j] * a[3 + j]
        if held[j] == 0.0:
            e = abs(w) - lim
            if e > excess:
                jc, excess = j, e
        else:
            e = inner - math.copysign(1.0, held[j]) * w
            if e > margin:
                jr, margin = j, e
    return jc, excess, jr, margin


@njit(cache=True)
def servo_solve4(base, leg0, leg1, r, u, D, tmax):  # pragma: no cover - compiled
    """Accelerations and servo torques of the coupled gear: (a (7,), tau (4,), solves).

    Solves M a = r + (0, 0, 0, tau) with tau_j = clip(u_j - D_j a_{3+j}, -tmax, tmax), the
    joint servos' law implicit in the step (rlg_sim.model.plant.servo_solve, generalised from one
    leg's two joints to all four). base, leg0, leg1, r: M and the generalised forces as
    coupled_solve takes them; u, D: 4 each; tmax [N m] (inf: no limit). `solves`: how many
    linear solves it took (> _MAX_ITER: the exhaustive fallback ran).

    The solution exists and is unique: M a - r - tau(a) is the gradient of a strictly convex
    function of a (M positive definite, each -tau_j non-decreasing in a_j), so it has one
    zero. The active set: every joint free; while some free joint's implicit torque is past
    the limit, hold the most violated one at the limit and solve again; else, while some
    held joint's implicit torque u - D a is back inside the limit, release the one most
    inside; else the set is consistent and its solution is the exact one. With four joints
    the usual case is one solve (none at the limit) or two. Such a rule can in principle
    revisit a set; after _MAX_ITER solves every one of the 3^4 sets is tried instead and the
    consistent one taken (the least inconsistent, against rounding), so the result is the
    exact solution either way.
    """
    held = (0.0, 0.0, 0.0, 0.0)  # 0: free; else the torque the joint is held at
    for it in range(_MAX_ITER):
        d, v = _held_inputs(held, u, D)
        a = coupled_solve(base, leg0, leg1, r, d, v)
        jc, _, jr, _ = _violation(a, held, u, D, tmax)
        if jc >= 0:
            held = _with(held, jc, math.copysign(tmax, u[jc] - D[jc] * a[3 + jc]))
        elif jr >= 0:
            held = _with(held, jr, 0.0)
        else:
            return a, _torques(a, held, d, v), it + 1
    best_a = a
    best_held = held
    best = math.inf
    for code in range(81):
        c = code
        trial = (0.0, 0.0, 0.0, 0.0)
        for j in range(4):
            k = c % 3
            c //= 3
            trial = _with(trial, j, 0.0 if k == 0 else (tmax if k == 1 else -tmax))
        d, v = _held_inputs(trial, u, D)
        a = coupled_solve(base, leg0, leg1, r, d, v)
        _, excess, _, margin = _violation(a, trial, u, D, tmax)
        worst = max(excess, margin)
        if worst < best:
            best, best_a, best_held = worst, a, trial
        if worst <= 0.0:
            break
    d, v = _held_inputs(best_held, u, D)
    return best_a, _torques(best_a, best_held, d, v), _MAX_ITER + 81


@njit(cache=True, inline="always")
def _torques(a, held, d, v):  # pragma: no cover - compiled
    """The servo torques of a solution: held ones at their limit, free ones u - D a."""
    return (v[0] - d[0] * a[3], v[1] - d[1] * a[4], v[2] - d[2] * a[5], v[3] - d[3] * a[6])


@njit(cache=True, inline="always")
def model_terms(mo):  # pragma: no cover - compiled
    """The constants coupled_terms reads, out of ModelConstants: ((m1, m2, Ma, Mc, Md, Me,
    g, m, m_b, I_b), left hip, right hip), scalars only (a call that takes them copies no
    arrays)."""
    return ((mo.m1, mo.m2, mo.Ma, mo.Mc, mo.Md, mo.Me, mo.g, mo.mass, mo.body_mass,
             mo.body_inertia), mo.hip[0], mo.hip[1])


@njit(cache=True, inline="always")
def coupled_terms(k, hip0, hip1, rot, rate, w, f0, fl0, kl0, e20, f1, fl1, kl1, e21, thrust,
                  wind_force, wind_moment):  # pragma: no cover - compiled
    """M and the generalised forces of one gear state, in coupled_solve's form.

    k, hip0, hip1: model_terms'; rot = e^{-i roll}; rate: roll rate [rad/s]; w: the 4
    joint rates [rad/s] (joint order); per leg the foot's ground force (world, complex) [N]
    and foot_point's fl, kl, e2; thrust [N] up, wind_force [N] along +x at the base's
    centre, wind_moment [N m] clockwise. Returns (base, leg0, leg1, r): base = (m, Mxt,
    Myt, Mtt), each leg's (bx1, by1, bt1, bx2, by2, bt2, c11, c12, c22), r the 7
    generalised forces [N, N m].
    """
    m1, m2, Ma, Mc, Md, Me, g, mass, body_mass, body_inertia = k
    t0 = leg_terms(m1, m2, Ma, Mc, Md, Me, g, hip0, 1.0, fl0, kl0, e20, w[0], w[1], rot,
                   rate, f0)
    t1 = leg_terms(m1, m2, Ma, Mc, Md, Me, g, hip1, -1.0, fl1, kl1, e21, w[2], w[3], rot,
                   rate, f1)
    base = (mass, t0[1] + t1[1], -(t0[0] + t1[0]), body_inertia + t0[2] + t1[2])
    r = (t0[12] + t1[12] + wind_force,
         t0[13] + t1[13] + thrust - body_mass * g,
         t0[14] + t1[14] + wind_moment,
         t0[15], t0[16], t1[15], t1[16])
    return base, t0[3:12], t1[3:12], r


@njit(cache=True)
def _dense_terms(mo, rot, rate, w, f0, fl0, kl0, e20, f1, fl1, kl1, e21, thrust, wind_force,
                 wind_moment):  # pragma: no cover - compiled
    """coupled_terms callable from Python (generalised_terms)."""
    k, hip0, hip1 = model_terms(mo)
    return coupled_terms(k, hip0, hip1, rot, rate, w, f0, fl0, kl0, e20, f1, fl1, kl1, e21,
                         thrust, wind_force, wind_moment)


@njit(cache=True)
def coupled_step(k, hip0, hip1, rot, rate, w, f0, fl0, kl0, e20, f1, fl1, kl1, e21, u, D,
                 tmax, thrust, wind_force, wind_moment):  # pragma: no cover - compiled
    """The coupled gear's accelerations and servo torques for one physics step.

    k, hip0, hip1: model_terms(ModelConstants); rot = e^{-i roll}; rate: roll rate
    [rad/s]; w: the 4 joint rates [rad/s]; the foot forces (world, complex) [N] and
    foot_point's (fl, kl, e2) per leg, from rlg_sim.model.plant.physics_step's contact; u, D (4
    each, joint order) and tmax [N m]: the servos' law (joint_inputs); thrust [N], wind
    force [N] and clockwise moment [N m] on the base. Returns (a, tau): the 7 accelerations
    (base's centre x'', y'' [m/s^2], roll'' [rad/s^2], joints [rad/s^2]) and the 4 servo
    torques [N m]; the caller integrates them (semi-implicit Euler, as the point-mass path).
    Scalars in, scalars out: the call copies no arrays.
    """
    base, leg0, leg1, r = coupled_terms(k, hip0, hip1, rot, rate, w, f0, fl0, kl0, e20, f1,
                                        fl1, kl1, e21, thrust, wind_force, wind_moment)
    a, tau, _ = servo_solve4(base, leg0, leg1, r, u, D, tmax)
    return a, tau


def generalised_terms(model: ModelConstants, q: NDArray, qd: NDArray, roll: float,
                      roll_rate: float, foot_force: NDArray, thrust: float = 0.0,
                      wind_force: float = 0.0, wind_moment: float = 0.0
                      ) -> tuple[NDArray, NDArray]:
    """M [kg, kg m, kg m^2] (7, 7) and the generalised forces r (7,) [N, N m] of one gear
    state, dense (for the tests; the step uses coupled_terms' structured form).

    q, qd: (2, 2) joint angles [rad] and rates [rad/s]; roll [rad], roll_rate [rad/s];
    foot_force: the ground's force on each foot, world, complex (2,) [N]; model:
    ModelConstants. M Q'' = r + (0, 0, 0, tau) are the equations of motion."""
    q = np.asarray(q, dtype=float).reshape(1, 2, 2)
    qd = np.asarray(qd, dtype=float).reshape(1, 2, 2)
    rot = complex(math.cos(roll), -math.sin(roll))
    legs = []
    for leg in range(2):
        _, _, _, fl, kl, e2 = foot_point(q[0, leg, 0], q[0, leg, 1], qd[0, leg, 0],
                                         qd[0, leg, 1], 0j, 0j, rot, roll_rate,
                                         model.hip[leg], MIRROR[leg], model.L1, model.L2)
        legs += [complex(foot_force[leg]), fl, kl, e2]
    base, leg0, leg1, r = _dense_terms(model, rot, roll_rate, tuple(qd.ravel()), *legs, thrust,
                                       wind_force, wind_moment)
    M = np.zeros((7, 7))
    m, mxt, myt, mtt = base
    M[0, 0] = M[1, 1] = m
    M[0, 2] = M[2, 0] = mxt
    M[1, 2] = M[2, 1] = myt
    M[2, 2] = mtt
    for k, lg in enumerate((leg0, leg1)):
        j = 3 + 2 * k
        M[:3, j] = M[j, :3] = lg[0:3]
        M[:3, j + 1] = M[j + 1, :3] = lg[3:6]
        M[j, j], M[j, j + 1], M[j + 1, j + 1] = lg[6], lg[7], lg[8]
        M[j + 1, j] = lg[7]
    return M, np.array(r)
