"""Ground under each foot as a function of horizontal position (paper Section III).

World frame: x horizontal to the right, y up, origin on the ground below the base's start.
Each foot f (0 = left, 1 = right) stands on its own line through height z0[f] at x = 0 with
gradient dh/dx = grad[f], plus an optional step: the ground is step_height higher for
x > step_x. That covers one slope (both feet on the same line), a step under one foot, and
independent ground heights and slopes under each foot, all with a leading batch axis.

Planar vectors are complex numbers x + i y throughout the plant: a rotation by angle a is a
multiplication by exp(i a), which keeps eq. 19-24 to one product each.

Two harder grounds build on the lines (every array with the batch axis, zero = absent):
- rough: bumps d(s) = sum_k a_k sin(kappa_k s + phi_k) normal to the line, as a function of
  the coordinate s along it (s = x on level ground); the local surface turns by
  atan(d'(s)) from the line. `rough_profile` draws the seeded components.
- deck: the lines roll by phi(t) = A sin(omega t) about an axis `depth` below their point at
  x = 0 and heave by H sin(omega_h t), as a ship deck does. Contact coordinates are taken in
  the deck's own frame (s is a material coordinate on the deck, so a stuck foot keeps its
  anchor) and the foot velocity is taken relative to the deck point under it.
`ground_frame` (compiled) gives the plant every foot's ground coordinates at time t.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from rlg_sim.params.params import TerrainParams

#: Sinusoids in a rough profile (fixed, so every batch has the same array shapes).
ROUGH_COMPONENTS = 6


@dataclass
class Terrain:
    """Batched ground description; arrays have shape (B, 2) (batch, foot) or (B, 1).

    Optional (default: absent): rough_amp [m], rough_k [rad/m], rough_phase [rad], (B, K),
    the bumps along each line; deck_roll_amp [rad], deck_roll_omega [rad/s],
    deck_heave_amp [m], deck_heave_omega [rad/s], deck_depth [m], (B, 1), the deck motion.
    """

    z0: NDArray  # m, height of each foot's ground line at x = 0
    grad: NDArray  # dh/dx of each foot's line
    step_x: NDArray  # m
    step_height: NDArray  # m (0: no step)
    rough_amp: NDArray | None = None
    rough_k: NDArray | None = None
    rough_phase: NDArray | None = None
    deck_roll_amp: NDArray | None = None
    deck_roll_omega: NDArray | None = None
    deck_heave_amp: NDArray | None = None
    deck_heave_omega: NDArray | None = None
    deck_depth: NDArray | None = None

    def __post_init__(self) -> None:
        b = self.z0.shape[0]
        for name in ("rough_amp", "rough_k", "rough_phase"):
            if getattr(self, name) is None:
                setattr(self, name, np.zeros((b, 1)))
        for name in ("deck_roll_amp", "deck_roll_omega", "deck_heave_amp", "deck_heave_omega",
                     "deck_depth"):
            if getattr(self, name) is None:
                setattr(self, name, np.zeros((b, 1)))
        alpha = np.arctan(self.grad)  # local ground angle, counter-clockwise from +x
        #: exp(-i alpha): world vector -> (tangential, normal) coordinates, eq. 19-20
        self.to_ground = np.exp(-1j * alpha)
        #: exp(+i alpha): (tangential, normal) force -> world vector, eq. 21-24
        self.to_world = np.exp(1j * alpha)
        self.has_step = bool(np.any(self.step_height != 0.0))
        self.has_rough = bool(np.any(self.rough_amp != 0.0))
        self.has_deck = bool(np.any(self.deck_roll_amp != 0.0)
                             or np.any(self.deck_heave_amp != 0.0))

    @property
    def batch(self) -> int:
        return self.z0.shape[0]

    @classmethod
    def concat(cls, parts: list[Terrain]) -> Terrain:
        """One batch of all the parts' entries, in order (rough components padded with 0)."""
        k = max(p.rough_amp.shape[1] for p in parts)

        def pad(a: NDArray) -> NDArray:
            return np.pad(a, ((0, 0), (0, k - a.shape[1])))

        out = {name: np.concatenate([getattr(p, name) for p in parts])
               for name in ("z0", "grad", "step_x", "step_height", "deck_roll_amp",
                            "deck_roll_omega", "deck_heave_amp", "deck_heave_omega",
                            "deck_depth")}
        for name in ("rough_amp", "rough_k", "rough_phase"):
            out[name] = np.concatenate([pad(getattr(p, name)) for p in parts])
        return cls(**out)

    def take(self, idx: NDArray | slice) -> Terrain:
        """The entries idx of this batch, as a new Terrain."""
        return Terrain(**{name: getattr(self, name)[idx] for name in (
            "z0", "grad", "step_x", "step_height", "rough_amp", "rough_k", "rough_phase",
            "deck_roll_amp", "deck_roll_omega", "deck_heave_amp", "deck_heave_omega",
            "deck_depth")})

    def line_height(self, x: NDArray) -> NDArray:
        """Height [m] at x = 0 of the ground line that holds the point above x, shape of x."""
        if not self.has_step:
            return self.z0 + 0.0 * x
        return self.z0 + self.step_height * (x > self.step_x)

    def height(self, x: NDArray, t: float = 0.0) -> NDArray:
        """Ground height [m] below horizontal position x [m] at time t [s], x of shape (B, 2).

        On rough ground the bump is taken at the line coordinate of x (exact on level
        ground, to first order in the bump slope elsewhere).
        """
        x = np.asarray(x, dtype=float)
        foot = x + 1j * (self.line_height(x) + self.grad * x)  # on the static line
        if not (self.has_deck or self.has_rough):
            return foot.imag
        w, _, to_world = self._frame(foot, t)
        # Move vertically by the signed normal gap (w.imag < 0: the ground is above the point).
        return foot.imag - w.imag / np.cos(np.angle(to_world))

    def surface_to_world(self, p: NDArray, t: float = 0.0) -> NDArray:
        """exp(i angle) of the ground surface under each world point p (complex x + i y [m],
        shape (B, 2): batch, foot) at time t [s], shape of p: what turns a foot's (friction,
        normal) components into a world force (rlg_sim.model.contact.ground_force_world), as the
        plant does (slopes, steps, bumps and the moving deck)."""
        p = np.asarray(p, dtype=complex)
        if not (self.has_deck or self.has_rough):
            return self.to_world + 0.0 * p
        return self._frame(p, t)[2]

    def _frame(self, p: NDArray, t: float):
        """ground_frame at the world points p (complex, (B, 2)) at rest, at time t."""
        return ground_frame(
            p.astype(complex), np.zeros_like(p, dtype=complex), float(t),
            self.line_height(p.real), self.to_ground, self.to_world, self.has_rough,
            self.rough_amp, self.rough_k, self.rough_phase, self.has_deck, self.deck_roll_amp,
            self.deck_roll_omega, self.deck_heave_amp, self.deck_heave_omega, self.deck_depth)

@njit(cache=True)
def ground_frame(foot_pos, foot_vel, t, line, to_ground, to_world, has_rough, rough_amp,
                 rough_k, rough_phase, has_deck, roll_amp, roll_omega, heave_amp, heave_omega,
                 depth):  # pragma: no cover - compiled
    """Ground coordinates of the feet at time t (ground_point per foot).

    foot_pos, foot_vel: world (complex), (B, 2); line: each foot's static line height at
    x = 0, (B, 2). Returns (w, vw, to_world_local): position and velocity relative to the
    ground in (tangential, normal) coordinates, and exp(i angle) of the surface under each
    foot. With no deck and no bumps this is exactly (p - i line) e^{-i alpha}, v e^{-i alpha}.
    """
    w = np.empty(foot_pos.shape, dtype=np.complex128)
    vw = np.empty(foot_pos.shape, dtype=np.complex128)
    tw = np.empty(foot_pos.shape, dtype=np.complex128)
    for i in range(foot_pos.shape[0]):
        # the terrain's arrays broadcast as numpy would: a batch of 1 serves every row
        e = i if to_ground.shape[0] > 1 else 0
        r = i if rough_amp.shape[0] > 1 else 0
        d = i if roll_amp.shape[0] > 1 else 0
        for j in range(foot_pos.shape[1]):
            jj = j if to_ground.shape[1] > 1 else 0
            w[i, j], vw[i, j], tw[i, j] = ground_point(
                foot_pos[i, j], foot_vel[i, j], t, line[i if line.shape[0] > 1 else 0,
                                                        j if line.shape[1] > 1 else 0],
                to_ground[e, jj], to_world[e, jj], has_rough, rough_amp, rough_k,
                rough_phase, r, has_deck, roll_amp[d, 0], roll_omega[d, 0], heave_amp[d, 0],
                heave_omega[d, 0], depth[d, 0])
    return w, vw, tw


@njit(cache=True)
def ground_point(p, v, t, line, to_ground, to_world, has_rough, rough_amp, rough_k,
                 rough_phase, row, has_deck, roll_amp, roll_omega, heave_amp, heave_omega,
                 depth):  # pragma: no cover - compiled
    """One foot's ground coordinates at time t: world position p and velocity v (complex),
    its line's height at x = 0 and rotations; the bumps (K,) and the deck motion of its entry.
    Returns (w, vw, to_world_local) as ground_frame."""
    if has_deck:
        phi = roll_amp * math.sin(roll_omega * t)
        phid = roll_amp * roll_omega * math.cos(roll_omega * t)
        heave = heave_amp * math.sin(heave_omega * t)
        heaved = heave_amp * heave_omega * math.cos(heave_omega * t)
        rot = complex(math.cos(phi), math.sin(phi))  # e^{i phi}
        # The line's point at x = 0 turns about the roll axis `depth` below it and heaves.
        origin = 1j * line + 1j * (depth * (rot - 1.0) + heave)
        origin_vel = -depth * phid * rot + 1j * heaved
        tg = to_ground * rot.conjugate()
        tw = to_world * rot
        rel = p - origin
        w = rel * tg
        # Velocity relative to the deck point under the foot: v - (o' + i phi' (p - o)).
        vw = (v - origin_vel - 1j * phid * rel) * tg
    else:
        w = (p - 1j * line) * to_ground
        vw = v * to_ground
        tw = to_world
    if has_rough:
        s = w.real
        d = 0.0
        dd = 0.0
        for k in range(rough_amp.shape[1]):
            arg = rough_k[row, k] * s + rough_phase[row, k]
            d += rough_amp[row, k] * math.sin(arg)
            dd += (rough_amp[row, k] * rough_k[row, k]) * math.cos(arg)
        # The surface turns by delta = atan(d'(s)) from the line; the normal gap is the
        # distance above the bump measured along the local normal. delta = 0 leaves w as is.
        delta = math.atan(dd)
        c = math.cos(delta)
        turn = complex(c, -math.sin(delta))  # e^{-i delta}
        w = complex(s, (w.imag - d) * c)
        vw = vw * turn
        tw = tw * turn.conjugate()
    return w, vw, tw


def rough_profile(amplitude: float, wavelength: float, seed: int,
                  n: int = ROUGH_COMPONENTS) -> tuple[NDArray, NDArray, NDArray]:
    """Seeded bump components: amplitudes [m], wavenumbers [rad/m], phases [rad], each (n,).

    Wavelengths log-uniform over one octave around `wavelength`, random phases, equal
    amplitudes scaled so that the profile's RMS height is `amplitude`.
    """
    rng = np.random.default_rng(seed)
    lam = wavelength * np.exp2(rng.uniform(-0.5, 0.5, n))
    phase = rng.uniform(0.0, 2 * np.pi, n)
    amp = np.full(n, amplitude * math.sqrt(2.0 / n))
    return amp, 2 * np.pi / lam, phase


def terrain_from_params(tp: TerrainParams, batch: int = 1, *,
                        slope: NDArray | None = None) -> Terrain:
    """Build a batch of terrains from the parameter file's `terrain` section.

    slope: optional per-entry slope [rad], (batch,), replacing tp.slope (kinds slope,
    rough and deck).
    """
    ones = np.ones((batch, 1))
    tilt = np.full(batch, tp.slope) if slope is None else np.asarray(slope, dtype=float)
    if tilt.shape != (batch,):
        raise ValueError(f"slope has shape {tilt.shape}, expected ({batch},)")
    zeros = np.zeros((batch, 1))
    extra: dict = {}
    if tp.kind in ("slope", "rough", "deck"):
        # Positive slope rises toward the left (-x): the paper's uphill left leg.
        z0 = ones * np.array((0.0, 0.0))
        # math.tan per entry: the same bits as a single run's terrain.
        g = -np.array([math.tan(a) for a in tilt.tolist()])
        grad = np.stack((g, g), axis=1)
        step_x, step_h = 0.0, 0.0
        if tp.kind == "rough" and tp.rough_amplitude > 0:
            a, k, ph = rough_profile(tp.rough_amplitude, tp.rough_wavelength, tp.rough_seed)
            extra = dict(rough_amp=ones * a, rough_k=ones * k, rough_phase=ones * ph)
        if tp.kind == "deck":
            extra = dict(
                deck_roll_amp=ones * tp.deck_roll_amplitude,
                deck_roll_omega=ones * (2 * math.pi / tp.deck_roll_period),
                deck_heave_amp=ones * tp.deck_heave_amplitude,
                deck_heave_omega=ones * (2 * math.pi / tp.deck_heave_period),
                deck_depth=ones * tp.deck_roll_axis_depth,
            )
    elif tp.kind == "step":
        z0, grad = ones * np.array((0.0, 0.0)), ones * np.array((0.0, 0.0))
        step_x, step_h = tp.step_x, tp.step_height
    elif tp.kind == "per_foot":
        z0 = ones * np.array((tp.left_height, tp.right_height))
        grad = ones * np.array((-math.tan(tp.left_slope), -math.tan(tp.right_slope)))
        step_x, step_h = 0.0, 0.0
    else:  # config validation keeps this out
        raise ValueError(f"terrain kind {tp.kind!r}: expected slope, step, per_foot, rough or "
                         "deck")
    return Terrain(z0=z0, grad=grad, step_x=ones * step_x + zeros,
                   step_height=ones * step_h + zeros, **extra)
