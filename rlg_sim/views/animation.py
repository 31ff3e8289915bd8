"""Landing animations: the gear as a stick figure on its terrain, its contact forces, and the
roll trace below with a moving time cursor; several landings overlaid. No ROS.

Three layers, each callable on its own (`rlg animate` and `rlg sim --animate` use all three):

- :func:`frame_geometry`: for a :class:`Scene` (the landings and the view) and an animation
  time, what one frame draws, as arrays (:class:`Frame`): per landing the base segment, the
  legs' polylines, the feet, the ground polyline, the force arrows and the roll at the
  cursor. The gear's points come from rlg_sim.model.gear_geometry.stick_figure (the one forward
  kinematics), the ground from the landing's rlg_sim.model.terrain.Terrain.
- :class:`Renderer`: a matplotlib figure (Agg backend, no display) whose artists are set
  from a Frame; :meth:`Renderer.draw` returns the frame's pixels.
- :func:`write_animation`: the frames of a Scene at `fps`, played `speed` times real time,
  into a GIF (Pillow) or an MP4 (imageio-ffmpeg's ffmpeg, H.264).

Frames: the planar world (x right, y up) [m], roll positive clockwise (right side down) [rad],
forces [N], times [s]. Each landing has its own clock (its Trace's t); the animation clock
tau is that clock minus the landing's ``offset_s``: its detected touchdown when the landings
are aligned at touchdown, so that a simulation and a prototype test touch down together.
Outside a landing's record its first or last state is held.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from rlg_sim.views.playback import DEFAULT_FPS, DEFAULT_SIZE

# The model's modules load numba; they are imported where used, so that `rlg --help` (which
# reads this module's defaults) stays as quick as the other commands keep it.
if TYPE_CHECKING:
    from rlg_sim.model.terrain import Terrain
    from rlg_sim.params.params import Params
    from rlg_sim.views.figures import Trace

#: Output formats by file extension: animations, and ".png" for one still frame.
FORMATS = (".gif", ".mp4", ".png")
#: Longest force arrow drawn [m] (the largest force of all landings), and the view's margin
#: around everything the gear reaches [m].
ARROW_MAX_M = 0.12
MARGIN_M = 0.04
#: Ground polyline samples across the view.
GROUND_SAMPLES = 240


class AnimationError(ValueError):
    """Something about an animation's request that cannot be done (one line: what, and what
    was expected)."""


@dataclass
class AnimatedLanding:
    """One landing to draw: its Trace on its own clock [s] (not shifted), the parameters
    that give its geometry and terrain, and offset_s [s], the own time at animation time 0
    (its touchdown when aligned, else 0)."""

    trace: Trace
    params: Params
    offset_s: float = 0.0
    terrain: Terrain = field(init=False)

    def __post_init__(self) -> None:
        from rlg_sim.model.terrain import terrain_from_params

        self.terrain = terrain_from_params(self.params.terrain)

    @property
    def span(self) -> tuple[float, float]:
        """The record's first and last time on the animation clock [s]."""
        return (float(self.trace.t[0]) - self.offset_s, float(self.trace.t[-1]) - self.offset_s)


def landings_for(traces_params: Sequence[tuple[Trace, Params]], align: bool
                 ) -> list[AnimatedLanding]:
    """AnimatedLandings of (Trace on its own clock, Params) pairs; align: each at its
    touchdown_s (AnimationError naming the label when a trace has none)."""
    out = []
    for trace, params in traces_params:
        if align and trace.touchdown_s is None:
            raise AnimationError(f"{trace.label}: no touchdown detected in it, cannot align "
                                 "it at touchdown (use --no-align to play it on its own clock)")
        out.append(AnimatedLanding(trace, params, trace.touchdown_s if align else 0.0))
    return out


@dataclass(frozen=True)
class LandingState:
    """One landing at one instant: its own time t [s] (clamped to the record), base centre
    base_xy (2,) [m], roll [rad], q (2, 2) [rad] (leg, joint), and the feet's normal and
    friction forces (2,) [N] in their ground frames (None when the landing has none).
    base_known: False when the base was placed by base_on_ground (no recorded position)."""

    t: float
    base_xy: NDArray
    roll: float
    q: NDArray
    normal: NDArray | None
    friction: NDArray | None
    base_known: bool


def base_on_ground(params: Params, terrain: Terrain, roll: float, q: NDArray, t: float,
                   x: float = 0.0) -> NDArray:
    """The base centre (2,) [m] at horizontal position x [m] so that, at roll [rad] and
    joint angles q (2, 2) [rad], the lower foot (relative to its ground at time t [s]) rests
    on it and the other is on or above its own.

    CHOICE for a landing without a recorded base position (a prototype's bag has only
    joint_states, imu/data and touchdown): the base stays above x = 0, where the plant starts
    it, and its height is the one that puts a foot on the ground under the measured roll.
    Before touchdown that draws the gear standing, not in the air: its height above ground
    is not measured.
    """
    from rlg_sim.model.gear_geometry import stick_figure

    rel = stick_figure(params, (x, 0.0), roll, q).feet  # (2, 2): the feet with the base at y = 0
    ground = terrain.height(rel[:, 0][None, :], t)[0]  # each foot's own ground line
    return np.array([x, float(np.max(ground - rel[:, 1]))])


def _interp(t: float, ts: NDArray, x: NDArray) -> NDArray:
    """x (n, ...) at t, linear between the samples ts (n,), held at the ends."""
    flat = x.reshape(len(ts), -1)
    out = np.array([np.interp(t, ts, flat[:, k]) for k in range(flat.shape[1])])
    return out.reshape(x.shape[1:])


def landing_state(landing: AnimatedLanding, tau: float) -> LandingState:
    """The landing at animation time tau [s]: its signals linearly interpolated at its own
    time tau + offset_s, held at the first or last sample outside the record."""
    tr = landing.trace
    t = float(np.clip(tau + landing.offset_s, tr.t[0], tr.t[-1]))
    roll = float(np.interp(t, tr.t, tr.roll))
    q = _interp(t, tr.t, tr.q).reshape(2, 2)
    if tr.base_xy is not None:
        base, known = _interp(t, tr.t, tr.base_xy), True
    else:
        base, known = base_on_ground(landing.params, landing.terrain, roll, q, t), False
    normal = None if tr.normal is None else _interp(t, tr.t, tr.normal)
    friction = None if tr.friction is None else _interp(t, tr.t, tr.friction)
    return LandingState(t, base, roll, q, normal, friction, known)


@dataclass(frozen=True)
class LandingFrame:
    """What one frame draws of one landing, in the planar world [m].

    base (2, 2): the base segment, left hip to right hip; legs (2, 3, 2): per leg (LEGS
    order) hip, knee, foot; feet (2, 2); ground (m, 2): the ground polyline across the view;
    force (2, 2) [N]: the ground's force on each foot in the world, and force_tip (2, 2)
    [m]: the arrow's tip, foot + force * the scene's force_scale (both None when the
    landing has no forces); roll [rad] at the cursor; state: what it was drawn from.
    """

    base: NDArray
    legs: NDArray
    feet: NDArray
    ground: NDArray
    force: NDArray | None
    force_tip: NDArray | None
    roll: float
    state: LandingState


@dataclass(frozen=True)
class Frame:
    """One frame: the animation time tau [s] (the cursor on the roll trace), the gear view's
    ylim (2,) [m] (the camera, camera_ylim) and each landing's LandingFrame, in the scene's
    order."""

    tau: float
    ylim: tuple[float, float]
    landings: tuple[LandingFrame, ...]


@dataclass(frozen=True)
class Scene:
    """The landings of one animation and what stays fixed across its frames: the animation
    time span start_s..end_s [s] (all the landings' records), the view's xlim (2,) [m] and
    height_m [m] (its width times the axes' aspect, so metres are square), floor_m [m] (the
    lowest the view's bottom goes: under the lowest ground the feet meet), force_scale [m/N]
    (arrow length per newton), and whether the clock is from touchdown."""

    landings: tuple[AnimatedLanding, ...]
    start_s: float
    end_s: float
    xlim: tuple[float, float]
    height_m: float
    floor_m: float
    force_scale: float
    aligned: bool

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


def camera_ylim(scene: Scene, top_m: float) -> tuple[float, float]:
    """The view's (bottom, top) [m] when the highest point of the gears (arrows included)
    is at top_m [m]: the bottom at floor_m, raised only as far as needed to keep that point
    MARGIN_M inside, so the camera follows a descending gear and rests once it is down."""
    bottom = max(scene.floor_m, top_m + MARGIN_M - scene.height_m)
    return (bottom, bottom + scene.height_m)


def _ground_polyline(landing: AnimatedLanding, xlim: tuple[float, float], t: float,
                     split_x: float) -> NDArray:
    """The ground under the view at the landing's own time t [s], (m, 2) [m].

    Each foot has its own ground line (terrain.kind per_foot); CHOICE: the left foot's is
    drawn left of split_x (the midpoint between the feet), the right foot's right of it. For
    every other kind both feet stand on the same ground, so the split changes nothing.
    A step is drawn vertical (samples just either side of step_x).
    """
    x = np.linspace(xlim[0], xlim[1], GROUND_SAMPLES)
    tr = landing.terrain
    edges = [split_x - 1e-9, split_x + 1e-9]
    if tr.has_step:
        sx = float(tr.step_x[0, 0])
        edges += [sx - 1e-9, sx + 1e-9]
    x = np.unique(np.concatenate([x, [e for e in edges if xlim[0] < e < xlim[1]]]))
    h = tr.height(np.stack([x, x], axis=1), t)  # (m, 2): each foot's ground at every x
    y = np.where(x <= split_x, h[:, 0], h[:, 1])
    return np.stack([x, y], axis=1)


def _landing_frame(scene: Scene, landing: AnimatedLanding, tau: float) -> LandingFrame:
    from rlg_sim.model.contact import ground_force_world
    from rlg_sim.model.gear_geometry import stick_figure

    st = landing_state(landing, tau)
    fig = stick_figure(landing.params, st.base_xy, st.roll, st.q)
    legs = np.stack([fig.hips, fig.knees, fig.feet], axis=1)  # (2, 3, 2): leg, point, xy
    ground = _ground_polyline(landing, scene.xlim, st.t, float(fig.feet[:, 0].mean()))
    force = tip = None
    if st.normal is not None and st.friction is not None:
        feet = (fig.feet[:, 0] + 1j * fig.feet[:, 1])[None, :]
        to_world = landing.terrain.surface_to_world(feet, st.t)
        f = ground_force_world(st.normal[None, :], st.friction[None, :], to_world)[0]
        force = np.stack([f.real, f.imag], axis=1)
        tip = fig.feet + scene.force_scale * force
    return LandingFrame(base=fig.hips.copy(), legs=legs, feet=fig.feet, ground=ground,
                        force=force, force_tip=tip, roll=st.roll, state=st)


def _top(lf: LandingFrame) -> float:
    """The highest point of a drawn gear [m]: hips, knees, feet and arrow tips."""
    top = float(lf.legs[..., 1].max())
    return top if lf.force_tip is None else max(top, float(lf.force_tip[:, 1].max()))


def frame_geometry(scene: Scene, tau: float) -> Frame:
    """What the frame at animation time tau [s] draws (Frame), every landing at tau."""
    landings = tuple(_landing_frame(scene, lnd, tau) for lnd in scene.landings)
    return Frame(float(tau), camera_ylim(scene, max(_top(lf) for lf in landings)), landings)


def _max_force(landing: AnimatedLanding) -> float:
    tr = landing.trace
    if tr.normal is None or tr.friction is None:
        return 0.0
    return float(np.max(np.hypot(tr.normal, tr.friction), initial=0.0))


def build_scene(landings: Sequence[AnimatedLanding], aligned: bool, aspect: float = 0.5,
                probe_frames: int = 60) -> Scene:
    """The Scene of `landings`: the time span of all their records on the animation clock,
    and a view, aspect [height / width of the axes], sized from the gears at probe_frames
    times spread over the span: wide enough for every point they reach plus MARGIN_M, tall
    enough for the tallest gear above its lowest foot plus the arrows (ARROW_MAX_M, the
    largest force of all landings), whichever needs the larger view; its floor under the
    lowest foot or ground under a foot."""
    from rlg_sim.model.gear_geometry import stick_figure

    if not landings:
        raise AnimationError("no landing to animate: expected at least one input")
    start = min(lnd.span[0] for lnd in landings)
    end = max(lnd.span[1] for lnd in landings)
    biggest = max(_max_force(lnd) for lnd in landings)
    scale = ARROW_MAX_M / biggest if biggest > 0 else 0.0
    xs, tall, floor = [], 0.0, math.inf
    for tau in np.linspace(start, end, probe_frames):
        for lnd in landings:
            st = landing_state(lnd, tau)
            fig = stick_figure(lnd.params, st.base_xy, st.roll, st.q)
            pts = np.concatenate([fig.hips, fig.knees, fig.feet])
            ground = lnd.terrain.height(fig.feet[:, 0][None, :], st.t)[0]
            xs.append(pts[:, 0])
            tall = max(tall, float(pts[:, 1].max() - fig.feet[:, 1].min()))
            floor = min(floor, float(fig.feet[:, 1].min()), float(ground.min()))
    xs = np.concatenate(xs)
    width = max(float(xs.max() - xs.min()) + 2 * MARGIN_M,
                (tall + (ARROW_MAX_M if scale > 0 else 0.0) + 2 * MARGIN_M) / aspect)
    mid = 0.5 * float(xs.max() + xs.min())
    return Scene(tuple(landings), start, end, (mid - width / 2, mid + width / 2),
                 width * aspect, floor - MARGIN_M, scale, aligned)


def frame_count(duration_s: float, speed: float, fps: float) -> int:
    """Frames of an animation of duration_s [s] played at `speed` times real time, fps
    frames per second of playback: one at the start and one every speed / fps seconds of
    the landing that is not past its end, floor(duration_s * fps / speed) + 1 (a 1e-9
    tolerance keeps an exact multiple from losing its last frame to rounding)."""
    return int(math.floor(duration_s * fps / speed + 1e-9)) + 1


def frame_times(scene: Scene, speed: float, fps: float) -> NDArray:
    """The animation time [s] of every frame, (frame_count,): start_s + k speed / fps."""
    n = frame_count(scene.duration_s, speed, fps)
    return scene.start_s + np.arange(n) * (speed / fps)


def gif_durations_ms(n: int, fps: float) -> list[int]:
    """Each GIF frame's display time [ms]: GIF counts in 10 ms units, so frame k lasts from
    round(k / fps) to round((k + 1) / fps), both in 10 ms units: at 30 fps 30, 30, 40, ...
    ms, and n frames take n / fps seconds to within 5 ms (not n times 30 or 40 ms)."""
    edges = np.round(np.arange(n + 1) * (100.0 / fps)).astype(int) * 10
    return [max(10, int(d)) for d in np.diff(edges)]


#: Where the renderer puts its axes, as figure fractions (left, bottom, width, height):
#: fixed, so that the gear view's aspect follows from the frame size alone (gear_aspect).
GEAR_AXES = (0.01, 0.33, 0.98, 0.65)
ROLL_AXES = (0.1, 0.09, 0.87, 0.19)


def gear_aspect(size: tuple[int, int]) -> float:
    """Height / width of the gear view for a frame of size (width, height) [px]."""
    return (GEAR_AXES[3] * size[1]) / (GEAR_AXES[2] * size[0])


class Renderer:
    """The matplotlib figure of a Scene, size (width, height) [px]: the gear above (metres
    square, no ticks: a 10 cm scale bar, since the camera moves), the roll [deg] of every
    landing below with the time cursor. Artists are made once and moved per frame (their
    data are the Frame's arrays, so a test can read back what was drawn): per landing k,
    ``ground[k]`` (and its fill, ``ground_fill[k]``), ``base[k]`` and ``legs[k]`` (Line2D),
    ``feet[k]`` (Line2D markers), ``forces[k]`` (Quiver, None without forces),
    ``roll_dot[k]``; and ``cursor`` (the roll axes' vertical line), ``clock`` (Text).
    Build the scene with aspect=gear_aspect(size)."""

    def __init__(self, scene: Scene, size: tuple[int, int] = DEFAULT_SIZE, dpi: float = 100.0):
        import matplotlib

        matplotlib.use("Agg")
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Polygon

        self.scene = scene
        self.size = (int(size[0]), int(size[1]))
        fig = Figure(figsize=(self.size[0] / dpi, self.size[1] / dpi), dpi=dpi)
        self.figure = fig
        self.canvas = FigureCanvasAgg(fig)
        gear_ax, roll_ax = fig.add_axes(GEAR_AXES), fig.add_axes(ROLL_AXES)
        self.gear_ax, self.roll_ax = gear_ax, roll_ax
        gear_ax.set_xlim(*scene.xlim)
        gear_ax.set_ylim(*camera_ylim(scene, -math.inf))
        gear_ax.set_xticks([])
        gear_ax.set_yticks([])
        width = scene.xlim[1] - scene.xlim[0]
        gear_ax.plot([0.02, 0.02 + 0.1 / width], [0.95, 0.95], color="0.3", linewidth=2,
                     transform=gear_ax.transAxes)
        gear_ax.text(0.02, 0.91, "10 cm", transform=gear_ax.transAxes, fontsize="x-small",
                     color="0.3", va="top")
        self.ground, self.base, self.legs, self.feet, self.forces, self.roll_dot = (
            [], [], [], [], [], [])
        self.ground_fill: list = []
        for k, lnd in enumerate(scene.landings):
            colour = f"C{k}"
            label = lnd.trace.label + ("" if lnd.trace.base_xy is not None
                                       else " (base placed on the ground)")
            # The ground in grey; a landing on other ground than the first's in its colour,
            # and one on the same ground not drawn twice.
            same = k > 0 and lnd.params.terrain == scene.landings[0].params.terrain
            ground_colour = "0.35" if k == 0 or same else colour
            (g,) = gear_ax.plot([], [], color=ground_colour, linewidth=1.5, alpha=0.7,
                                visible=not same)
            fill = Polygon(np.zeros((3, 2)), closed=True, facecolor=ground_colour, alpha=0.12,
                           edgecolor="none", visible=not same)
            gear_ax.add_patch(fill)
            self.ground_fill.append(fill)
            (b,) = gear_ax.plot([], [], color=colour, linewidth=5, solid_capstyle="round",
                                linestyle="-" if lnd.trace.base_xy is not None else "--",
                                label=label)
            legs = [gear_ax.plot([], [], color=colour, linewidth=2.5, marker="o",
                                 markersize=4)[0] for _ in range(2)]
            (f,) = gear_ax.plot([], [], linestyle="none", marker="o", markersize=7,
                                color=colour)
            q = None
            if lnd.trace.normal is not None and lnd.trace.friction is not None:
                q = gear_ax.quiver([0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0],
                                   angles="xy", scale_units="xy", scale=1.0, color=colour,
                                   width=0.005, alpha=0.8)
            self.ground.append(g)
            self.base.append(b)
            self.legs.append(legs)
            self.feet.append(f)
            self.forces.append(q)
            roll_ax.plot(lnd.trace.t - lnd.offset_s, np.degrees(lnd.trace.roll), color=colour,
                         linewidth=1, label=lnd.trace.label)
            (dot,) = roll_ax.plot([], [], marker="o", markersize=4, color=colour)
            self.roll_dot.append(dot)
        gear_ax.legend(loc="upper right", fontsize="small")
        roll_ax.set_xlim(scene.start_s, scene.end_s)
        roll_ax.set_ylabel("roll [deg]", fontsize="small")
        roll_ax.set_xlabel("time from touchdown [s]" if scene.aligned else "time [s]",
                           fontsize="small")
        roll_ax.tick_params(labelsize="x-small")
        roll_ax.grid(True, alpha=0.25)
        self.cursor = roll_ax.axvline(scene.start_s, color="k", linewidth=1)
        self.clock = gear_ax.text(0.5, 0.97, "", transform=gear_ax.transAxes,
                                  fontsize="small", ha="center", va="top")
        if scene.force_scale > 0:
            gear_ax.text(0.02, 0.02, f"contact force arrows: {0.1 / scene.force_scale:.0f} N "
                         "per 10 cm", transform=gear_ax.transAxes, fontsize="x-small",
                         color="0.3")
        # Blitting: the axes, the labels and the roll traces are drawn once; each frame
        # restores that background and draws only the artists that move (a full redraw is
        # ~70 ms a frame, mostly text; this is a few ms). The gear view has no ticks or grid,
        # so its moving camera leaves the background valid.
        self.moving = [*self.ground_fill, *self.ground, *self.base,
                       *(ln for pair in self.legs for ln in pair), *self.feet,
                       *(q for q in self.forces if q is not None),
                       *self.roll_dot, self.cursor, self.clock]
        for artist in self.moving:
            artist.set_animated(True)
        self.canvas.draw()
        self._background = self.canvas.copy_from_bbox(fig.bbox)

    def update(self, frame: Frame) -> None:
        """Set every artist from the frame (no drawing)."""
        for k, lf in enumerate(frame.landings):
            self.ground[k].set_data(lf.ground[:, 0], lf.ground[:, 1])
            below = frame.ylim[0] - 1.0  # the fill reaches under the view's bottom
            self.ground_fill[k].set_xy(np.concatenate(
                [lf.ground, [[lf.ground[-1, 0], below], [lf.ground[0, 0], below]]]))
            self.base[k].set_data(lf.base[:, 0], lf.base[:, 1])
            for j in range(2):
                self.legs[k][j].set_data(lf.legs[j, :, 0], lf.legs[j, :, 1])
            self.feet[k].set_data(lf.feet[:, 0], lf.feet[:, 1])
            if self.forces[k] is not None and lf.force_tip is not None:
                self.forces[k].set_offsets(lf.feet)
                d = lf.force_tip - lf.feet
                self.forces[k].set_UVC(d[:, 0], d[:, 1])
            self.roll_dot[k].set_data([frame.tau], [math.degrees(lf.roll)])
        self.gear_ax.set_ylim(*frame.ylim)
        self.cursor.set_xdata([frame.tau, frame.tau])
        clock = "from touchdown" if self.scene.aligned else ""
        self.clock.set_text(f"t = {frame.tau:+.3f} s {clock}".rstrip())

    def draw(self, frame: Frame) -> NDArray:
        """The frame's pixels, (height, width, 3) uint8 RGB."""
        self.update(frame)
        self.canvas.restore_region(self._background)
        for artist in self.moving:
            self.figure.draw_artist(artist)
        rgba = np.asarray(self.canvas.buffer_rgba())
        return np.ascontiguousarray(rgba[..., :3])


def check_playback(speed: float, fps: float) -> None:
    """AnimationError unless speed and fps are positive finite numbers."""
    if not (math.isfinite(speed) and speed > 0):
        raise AnimationError(f"speed {speed:g}: expected a positive number (1 = real time, "
                             "2 = twice as fast)")
    if not (math.isfinite(fps) and 0 < fps <= 1000):
        raise AnimationError(f"fps {fps:g}: expected frames per second above 0, up to 1000")


def output_format(path: Path) -> str:
    """".gif", ".mp4" or ".png" (a still) from the file name; AnimationError for any other
    extension."""
    ext = Path(path).suffix.lower()
    if ext not in FORMATS:
        raise AnimationError(f"{path}: unknown animation format {ext or '(no extension)'!r}: "
                             "expected a file name ending in .gif or .mp4 (or .png for one "
                             "still frame)")
    return ext


def check_size(size: tuple[int, int]) -> None:
    """AnimationError unless the frame size (width, height) [px] is at least 64 x 64."""
    if min(size) < 64 or max(size) > 8192:
        raise AnimationError(f"size {size[0]}x{size[1]}: expected 64 to 8192 pixels each way")


def write_still(scene: Scene, path: Path, tau: float, size: tuple[int, int] = DEFAULT_SIZE
                ) -> Path:
    """The frame at animation time tau [s] as a PNG (Pillow, palette colours: a small file
    for a README). Returns path."""
    from PIL import Image

    check_size(size)
    rgb = Renderer(scene, size).draw(frame_geometry(scene, tau))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(rgb).quantize(colors=128, method=Image.Quantize.FASTOCTREE,
                                  dither=Image.Dither.NONE).save(path, optimize=True)
    return path


def write_animation(scene: Scene, path: Path, *, speed: float = 1.0, fps: float = DEFAULT_FPS,
                    size: tuple[int, int] = DEFAULT_SIZE,
                    progress: Callable[[int, int], None] | None = None) -> int:
    """Render every frame of the scene (frame_times) into `path` (.gif or .mp4) and return
    the number of frames. speed: landing seconds per second of playback (1 = real time);
    fps: frames per second of playback; size: (width, height) [px]; progress(done, total)
    after each frame. A GIF's frame times are whole 10 ms (gif_durations_ms); an MP4 (H.264,
    yuv420p) needs even sizes, so an odd one is rounded up by imageio-ffmpeg."""
    ext = output_format(path)
    check_playback(speed, fps)
    check_size(size)
    if ext == ".png":
        raise AnimationError(f"{path}: a .png is one still frame (write_still), not an "
                             "animation")
    times = frame_times(scene, speed, fps)
    renderer = Renderer(scene, size)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = (renderer.draw(frame_geometry(scene, tau)) for tau in times)
    if ext == ".gif":
        _write_gif(frames, path, len(times), fps, progress)
    else:
        _write_mp4(frames, path, renderer.size, fps, len(times), progress)
    return len(times)


def _write_gif(frames, path: Path, n: int, fps: float, progress) -> None:
    """Pillow's GIF writer stores a frame identical to the one before it as more time on
    that one (so a GIF of a landing played very slowly, whose frames do not change, can hold
    fewer than n frames; it still plays for the same time)."""
    from PIL import Image

    images = []
    for k, rgb in enumerate(frames):
        # One adaptive palette per frame: the colours of anti-aliased lines differ per frame.
        images.append(Image.fromarray(rgb).quantize(colors=128, method=Image.Quantize.FASTOCTREE,
                                                    dither=Image.Dither.NONE))
        if progress:
            progress(k + 1, n)
    images[0].save(path, save_all=True, append_images=images[1:], loop=0,
                   duration=gif_durations_ms(n, fps), disposal=1)


def _write_mp4(frames, path: Path, size: tuple[int, int], fps: float, n: int,
               progress) -> None:
    import imageio_ffmpeg

    writer = imageio_ffmpeg.write_frames(str(path), size, fps=fps, codec="libx264",
                                         pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
                                         macro_block_size=2, ffmpeg_log_level="error")
    writer.send(None)  # start ffmpeg
    try:
        for k, rgb in enumerate(frames):
            writer.send(rgb.tobytes())
            if progress:
                progress(k + 1, n)
    finally:
        writer.close()


def animate(traces_params: Sequence[tuple[Trace, Params]], path: Path, *, align: bool = True,
            speed: float = 1.0, fps: float = DEFAULT_FPS, size: tuple[int, int] = DEFAULT_SIZE,
            progress: Callable[[int, int], None] | None = None, still_at: float = 0.0) -> int:
    """The animation of the landings (each a Trace on its own clock with its Params) into
    `path`; aligned at touchdown when `align`. Returns the number of frames written. A .png
    path gets the one frame at animation time still_at [s] (write_still)."""
    ext = output_format(path)  # refuse a bad name before any work
    check_playback(speed, fps)
    check_size(size)
    scene = build_scene(landings_for(traces_params, align), align, gear_aspect(size))
    if ext == ".png":
        write_still(scene, path, still_at, size)
        return 1
    return write_animation(scene, path, speed=speed, fps=fps, size=size, progress=progress)
