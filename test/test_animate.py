"""`rlg animate` and rlg_sim.views.animation: the geometry of a frame is the forward kinematics at
that time and is what the renderer drew; GIF and MP4 decode with the expected frames; several
landings (a simulation, a prototype's bag without base position, a simulated graph's bag)
overlay aligned at touchdown; `rlg sim --out --animate`; bad input refused in one line.

Landings are short (1.5 s at 1 m/s descent, touchdown at 0.83 s, true roll) and the frames
small and few, so each test takes seconds."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image

from rlg_nodes import cli
from rlg_nodes.bags import BagWriter, load_landings, read_landing
from rlg_nodes.bags.format import typestore
from rlg_sim import load_params
from rlg_sim.loop.landing import run_landing
from rlg_sim.model.leg import foot_point
from rlg_sim.model.plant_arrays import JOINT_NAMES, MIRROR
from rlg_sim.model.terrain import terrain_from_params
from rlg_sim.views.animation import (
    Renderer,
    build_scene,
    frame_count,
    frame_geometry,
    gear_aspect,
    gif_durations_ms,
    landing_state,
    landings_for,
)
from rlg_sim.views.figures import Trace, trace_from_series

SIZE = (320, 256)
SHORT = {"scenario.duration_s": 1.5, "scenario.descent_rate_m_s": 1.0}


def _rlg(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rlg_nodes.cli", *args], capture_output=True,
                          text=True, timeout=300)


@pytest.fixture(scope="module")
def short_run():
    """A short landing run in process: (params, series, summary)."""
    params = load_params().with_overrides(SHORT)
    run = run_landing(params, record=True)
    return params, run.series, run.summary()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """`rlg sim --out` of a short landing on an 8 degree slope (the CLI, as a user runs it)."""
    d = tmp_path_factory.mktemp("runs") / "sim8"
    r = _rlg("sim", "--true-roll", "--slope", "8", "--duration", "1.5", "--descent-rate",
             "1.0", "--out", str(d))
    assert r.returncode == 0, r.stderr
    return d


def _stamp(t: float):
    ts = typestore()
    sec, nsec = divmod(int(round(t * 1e9)), 10**9)
    return ts.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)


def write_landing_bag(path: Path, series: dict, touchdown_s: float, *, truth: bool,
                      t0: float = 0.0, every: int = 5) -> Path:
    """A bag of a headless landing, every `every`-th control period, stamped t0 [s] plus
    the landing's time (a prototype's clock is the wall clock): what a prototype
    records (joint_states, imu/data, touchdown) and, with `truth`, what the simulated graph
    adds (sim/roll, sim/base_pose in REP 103's world, sim/contact/<leg>), as sim_plant
    publishes them (rlg_nodes.sim_plant: base_pose y = -planar x, z = planar y)."""
    ts = typestore()
    T = ts.types
    header = T["std_msgs/msg/Header"]
    w = BagWriter(path)
    w.open()
    conns = {name: w.add_topic(f"/{name}", msgtype) for name, msgtype in (
        ("joint_states", "sensor_msgs/msg/JointState"), ("imu/data", "sensor_msgs/msg/Imu"),
        ("touchdown", "std_msgs/msg/Bool"))}
    if truth:
        conns["sim/roll"] = w.add_topic("/sim/roll", "std_msgs/msg/Float64")
        conns["sim/base_pose"] = w.add_topic("/sim/base_pose", "geometry_msgs/msg/PoseStamped")
        for leg in ("left", "right"):
            conns[f"sim/contact/{leg}"] = w.add_topic(f"/sim/contact/{leg}",
                                                      "geometry_msgs/msg/WrenchStamped")

    def put(name: str, t: float, msg) -> None:
        w.write(conns[name], int(round(t * 1e9)), ts.serialize_cdr(msg, msg.__msgtype__))

    vec3, quat = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    t_all = series["t"]
    sent_touchdown = False
    put("touchdown", t0 + float(t_all[0]), T["std_msgs/msg/Bool"](data=False))
    for k in range(0, len(t_all), every):
        t = t0 + float(t_all[k])
        h = header(stamp=_stamp(t), frame_id="")
        put("joint_states", t, T["sensor_msgs/msg/JointState"](
            header=h, name=list(JOINT_NAMES), position=series["q"][k, 0].astype(float),
            velocity=np.zeros(4), effort=series["tau"][k, 0].astype(float)))
        half = 0.5 * float(series["roll"][k, 0])
        put("imu/data", t, T["sensor_msgs/msg/Imu"](
            header=h, orientation=quat(x=math.sin(half), y=0.0, z=0.0, w=math.cos(half)),
            orientation_covariance=np.zeros(9), angular_velocity=vec3(x=0.0, y=0.0, z=0.0),
            angular_velocity_covariance=np.zeros(9),
            linear_acceleration=vec3(x=0.0, y=0.0, z=9.81),
            linear_acceleration_covariance=np.zeros(9)))
        if truth:
            put("sim/roll", t, T["std_msgs/msg/Float64"](data=2 * half))
            base = complex(series["base"][k, 0])
            pose = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=0.0, y=-base.real, z=base.imag),
                orientation=quat(x=math.sin(half), y=0.0, z=0.0, w=math.cos(half)))
            put("sim/base_pose", t, T["geometry_msgs/msg/PoseStamped"](header=h, pose=pose))
            for j, leg in enumerate(("left", "right")):
                force = vec3(x=float(series["friction"][k, 0, j]), y=0.0,
                             z=float(series["normal"][k, 0, j]))
                wrench = T["geometry_msgs/msg/Wrench"](force=force,
                                                       torque=vec3(x=0.0, y=0.0, z=0.0))
                put(f"sim/contact/{leg}", t, T["geometry_msgs/msg/WrenchStamped"](
                    header=header(stamp=_stamp(t), frame_id=f"{leg}_foot_ground"),
                    wrench=wrench))
        if not sent_touchdown and t >= t0 + touchdown_s:
            put("touchdown", t, T["std_msgs/msg/Bool"](data=True))  # after this state
            sent_touchdown = True
    w.close()
    return path


def _fk(params, base_xy, roll, q) -> np.ndarray:
    """Hips, knees and feet (3, 2, 2) by rlg_sim.model.leg.foot_point, the plant's own FK."""
    hips = (-params.base.length / 2, params.base.length / 2)
    rot = complex(math.cos(roll), -math.sin(roll))
    pos = complex(*base_xy)
    out = np.zeros((3, 2, 2))
    for i in range(2):
        for p, length in ((0, None), (1, 0.0), (2, params.leg.L2)):
            if length is None:  # the hip: the base frame point itself
                w = pos + complex(hips[i]) * rot
            else:
                w = foot_point(q[i, 0], q[i, 1], 0.0, 0.0, pos, 0j, rot, 0.0, complex(hips[i]),
                               MIRROR[i], params.leg.L1, length)[0]
            out[p, i] = (w.real, w.imag)
    return out


def _pixel_rgb(renderer: Renderer, img: np.ndarray, xy) -> np.ndarray:
    """The pixel of the rendered frame under the data point xy of the gear axes."""
    x, y = renderer.gear_ax.transData.transform(xy)
    return img[img.shape[0] - 1 - int(round(y)), int(round(x))].astype(int)


def test_frame_geometry_is_the_forward_kinematics_and_what_is_drawn(short_run):
    """At sample times and between them, each frame's hips, knees and feet are the plant's
    foot_point at the landing's (interpolated) state; the ground is the terrain's height;
    the arrows are the contact forces turned into the world; and the renderer's artists
    hold exactly those arrays, with the landing's colour under each foot."""
    params, series, summary = short_run
    trace = trace_from_series(series, "sim", summary["lc_trigger_s"])
    scene = build_scene(landings_for([(trace, params)], align=True), True, gear_aspect(SIZE))
    renderer = Renderer(scene, SIZE)
    terrain = terrain_from_params(params.terrain)
    t, offset = series["t"], trace.touchdown_s
    k_touch = int(np.argmax(series["normal"][:, 0].max(axis=1) > 0))
    checked_forces = 0
    for k, frac in ((k_touch + 40, 0.0), (k_touch + 97, 0.37), (200, 0.5), (len(t) - 1, 0.0)):
        own = t[k] + frac * (t[min(k + 1, len(t) - 1)] - t[k])
        tau = own - offset
        frame = frame_geometry(scene, tau)
        lf = frame.landings[0]
        # the state, interpolated independently here from the run's series
        q = np.array([np.interp(own, t, series["q"][:, 0, j]) for j in range(4)]).reshape(2, 2)
        roll = np.interp(own, t, series["roll"][:, 0])
        base = (np.interp(own, t, series["base"][:, 0].real),
                np.interp(own, t, series["base"][:, 0].imag))
        want = _fk(params, base, roll, q)
        np.testing.assert_allclose(lf.legs.transpose(1, 0, 2), want, atol=1e-12)
        np.testing.assert_allclose(lf.base, want[0], atol=1e-12)
        np.testing.assert_allclose(lf.feet, want[2], atol=1e-12)
        assert lf.roll == pytest.approx(roll, abs=1e-15)
        # the ground polyline is the terrain's height at its x, at the landing's own time
        gx = lf.ground[:, 0]
        np.testing.assert_allclose(lf.ground[:, 1], terrain.height(np.stack([gx, gx], 1),
                                                                   own)[:, 0], atol=1e-12)
        # forces: (friction, normal) in the slope's frame, turned by the slope angle
        n = np.array([np.interp(own, t, series["normal"][:, 0, j]) for j in range(2)])
        f = np.array([np.interp(own, t, series["friction"][:, 0, j]) for j in range(2)])
        a = -params.terrain.slope  # the ground falls to the right: angle -slope from +x
        fx = f * math.cos(a) - n * math.sin(a)
        fy = f * math.sin(a) + n * math.cos(a)
        np.testing.assert_allclose(lf.force, np.stack([fx, fy], 1), atol=1e-9)
        np.testing.assert_allclose(lf.force_tip, lf.feet + scene.force_scale * lf.force,
                                   atol=1e-12)
        checked_forces += int(np.any(n > 0))

        img = renderer.draw(frame)
        assert img.shape == (SIZE[1], SIZE[0], 3)
        for j in range(2):
            np.testing.assert_array_equal(renderer.legs[0][j].get_xydata(), lf.legs[j])
        np.testing.assert_array_equal(renderer.base[0].get_xydata(), lf.base)
        np.testing.assert_array_equal(renderer.feet[0].get_xydata(), lf.feet)
        np.testing.assert_array_equal(renderer.ground[0].get_xydata(), lf.ground)
        quiver = renderer.forces[0]
        np.testing.assert_allclose(quiver.get_offsets(), lf.feet)
        np.testing.assert_allclose(np.stack([quiver.U, quiver.V], 1), lf.force_tip - lf.feet)
        assert tuple(renderer.gear_ax.get_ylim()) == frame.ylim
        assert list(renderer.cursor.get_xdata()) == [tau, tau]
        np.testing.assert_allclose(renderer.roll_dot[0].get_xydata(),
                                   [[tau, math.degrees(roll)]])
        # and the pixels: the landing's colour C0 (#1f77b4) at the centre of each foot
        for j in range(2):
            np.testing.assert_allclose(_pixel_rgb(renderer, img, lf.feet[j]), (31, 119, 180),
                                       atol=12)
    assert checked_forces >= 2  # the frames after touchdown had a foot on the ground


@pytest.mark.parametrize("kind", ["slope", "step", "per_foot", "rough", "deck"])
def test_a_base_without_position_rests_its_lower_foot_on_every_terrain(short_run, kind):
    """A landing without base position (a prototype's) is drawn with the lower foot on its
    own ground under the measured roll; the ground drawn is the terrain's, each foot's on
    its side for per_foot, and a deck's moves."""
    params, series, _ = short_run
    over = {"terrain.kind": kind, "terrain.step_x_m": 0.02, "terrain.step_height_m": 0.03,
            "terrain.left_height_m": 0.04, "terrain.right_slope_rad": 0.1}
    params = params.with_overrides(over)
    tr = trace_from_series(series, "proto", None)
    tr = Trace(tr.label, tr.t, tr.roll, tr.leg_length, tr.q, tr.tau, tr.lc_active, 1.0)
    scene = build_scene(landings_for([(tr, params)], align=True), True, gear_aspect(SIZE))
    terrain = terrain_from_params(params.terrain)
    grounds = []
    for tau in (-0.5, 0.0, 0.3):
        lf = frame_geometry(scene, tau).landings[0]
        assert not lf.state.base_known and lf.force is None
        gap = lf.feet[:, 1] - terrain.height(lf.feet[:, 0][None, :], 1.0 + tau)[0]
        assert min(gap) == pytest.approx(0.0, abs=1e-12) and max(gap) >= -1e-12
        assert lf.state.base_xy[0] == 0.0
        gx = lf.ground[:, 0]
        h = terrain.height(np.stack([gx, gx], 1), 1.0 + tau)
        split = lf.feet[:, 0].mean()
        np.testing.assert_allclose(lf.ground[:, 1], np.where(gx <= split, h[:, 0], h[:, 1]),
                                   atol=1e-12)
        # the drawn ground at the view's edges, away from the split (which moves)
        edges = np.array([scene.xlim[0] + 0.01, scene.xlim[1] - 0.01])
        grounds.append(np.interp(edges, gx, lf.ground[:, 1]))
    moved = np.max(np.abs(grounds[0] - grounds[2]))
    assert (moved > 1e-3) if kind == "deck" else (moved < 1e-12)


def test_gif_decodes_with_the_expected_frames_and_playback_time(run_dir, tmp_path):
    out = tmp_path / "landing.gif"
    r = _rlg("animate", str(run_dir), "--out", str(out), "--fps", "12", "--speed", "2",
             "--size", f"{SIZE[0]}x{SIZE[1]}")
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""  # no progress bar when stderr is not a terminal
    data = np.loadtxt(run_dir / "landing.csv", delimiter=",", skiprows=1, usecols=0)
    duration = data[-1] - data[0]
    # one frame at the start and one every speed / fps = 1/6 s of the landing not past its
    # end: floor(duration * fps / speed) + 1
    want = math.floor(duration * 12 / 2 + 1e-9) + 1
    assert frame_count(duration, 2.0, 12.0) == want == 9
    assert f"{want} frames" in r.stdout
    with Image.open(out) as im:
        assert im.n_frames == want and im.size == SIZE
        durations = []
        for k in range(im.n_frames):
            im.seek(k)
            durations.append(im.info["duration"])
    assert durations == gif_durations_ms(want, 12.0)
    assert sum(durations) == pytest.approx(1000 * want / 12, abs=5)  # playback time


def test_gif_durations_keep_real_time_in_10_ms_units():
    d = gif_durations_ms(90, 30.0)
    assert set(d) == {30, 40} and sum(d) == 3000
    assert gif_durations_ms(3, 10.0) == [100, 100, 100]


def test_mp4_decodes_with_the_expected_frames_and_size(run_dir, tmp_path):
    out = tmp_path / "landing.mp4"
    r = _rlg("animate", str(run_dir), "--out", str(out), "--fps", "10",
             "--size", f"{SIZE[0]}x{SIZE[1]}")
    assert r.returncode == 0, r.stderr
    data = np.loadtxt(run_dir / "landing.csv", delimiter=",", skiprows=1, usecols=0)
    want = math.floor((data[-1] - data[0]) * 10 + 1e-9) + 1
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = reader.__next__()
    assert tuple(meta["size"]) == SIZE and meta["fps"] == pytest.approx(10.0)
    frames = [f for f in reader]
    assert len(frames) == want == 15
    assert all(len(f) == SIZE[0] * SIZE[1] * 3 for f in frames)
    # the frames are pictures of the landing, not blank: they differ from one another
    first, last = (np.frombuffer(f, np.uint8) for f in (frames[0], frames[-1]))
    assert np.mean(first != last) > 0.001


def test_a_simulation_and_bags_overlay_aligned_at_touchdown(run_dir, short_run, tmp_path):
    """A sim run (8 degrees), a prototype's bag (joint_states, imu/data, touchdown only) and
    a simulated graph's bag (with base pose and contact forces) of another landing (12
    degrees): read by load_landings, they are drawn each in its colour with its label, and
    at animation time 0 each is at its own detected touchdown."""
    params, series, summary = short_run
    td = summary["lc_trigger_s"]
    # the prototype's bag on a wall clock, the graph's on a clock of its own
    proto = write_landing_bag(tmp_path / "proto", series, td, truth=False, t0=1.7e9)
    graph = write_landing_bag(tmp_path / "graph", series, td, truth=True, t0=7.0)
    # the graph bag's truth, read back: planar base and forces as the series has them
    sig = read_landing(graph)
    rows = np.arange(0, len(series["t"]), 5)
    np.testing.assert_allclose(sig.base_xy[:, 0], series["base"][rows, 0].real, atol=1e-12)
    np.testing.assert_allclose(sig.base_xy[:, 1], series["base"][rows, 0].imag, atol=1e-12)
    assert read_landing(proto).contact == () and len(read_landing(proto).base_t) == 0

    loaded = load_landings([run_dir, proto, graph], ["sim 8 deg", "prototype", "graph"],
                           align=False)
    # the run's own params.yaml, the package's file for the bags
    assert loaded[0][1].terrain.slope == pytest.approx(math.radians(8))
    assert loaded[1][1].terrain.slope == pytest.approx(math.radians(12))
    (sim_tr, _), (proto_tr, _), (graph_tr, _) = loaded
    assert proto_tr.base_xy is None and proto_tr.normal is None
    np.testing.assert_allclose(graph_tr.normal, series["normal"][rows, 0], atol=1e-12)
    scene = build_scene(landings_for(loaded, align=True), True, gear_aspect(SIZE))
    frame = frame_geometry(scene, 0.0)
    for (tr, _), lf in zip(loaded, frame.landings, strict=True):
        assert lf.state.t == pytest.approx(tr.touchdown_s, abs=1e-12)
    assert proto_tr.touchdown_s == pytest.approx(1.7e9 + td, abs=0.006)
    assert graph_tr.touchdown_s == pytest.approx(7.0 + td, abs=0.006)
    assert [lf.state.base_known for lf in frame.landings] == [True, False, True]
    assert frame.landings[0].force is not None and frame.landings[1].force is None
    # the prototype drawn on the 12 degree ground, lower foot on it
    lf = frame.landings[1]
    terrain = terrain_from_params(loaded[1][1].terrain)
    gap = lf.feet[:, 1] - terrain.height(lf.feet[:, 0][None, :])[0]
    assert min(gap) == pytest.approx(0.0, abs=1e-12)
    renderer = Renderer(scene, SIZE)
    labels = [t.get_text() for t in renderer.gear_ax.get_legend().get_texts()]
    assert labels == ["sim 8 deg", "prototype (base placed on the ground)", "graph"]
    colours = {renderer.legs[k][0].get_color() for k in range(3)}
    assert len(colours) == 3
    # the animation clock spans every record, each at its touchdown
    assert scene.start_s == pytest.approx(min(tr.t[0] - tr.touchdown_s for tr, _ in loaded))
    assert scene.end_s == pytest.approx(max(tr.t[-1] - tr.touchdown_s for tr, _ in loaded))
    # and the command draws all three into one GIF
    out = tmp_path / "overlay.gif"
    assert cli.main(["animate", str(run_dir), str(proto), str(graph), "--out", str(out),
                     "--fps", "4", "--size", f"{SIZE[0]}x{SIZE[1]}"]) == 0
    with Image.open(out) as im:
        assert im.n_frames == frame_count(scene.duration_s, 1.0, 4.0)
    # held at the ends: before a record starts, its first state
    early = landing_state(scene.landings[0], scene.start_s - 1.0)
    assert early.t == sim_tr.t[0]


def test_sim_out_animate_writes_landing_gif(tmp_path):
    r = _rlg("sim", "--true-roll", "--duration", "1.0", "--descent-rate", "1.2", "--out",
             str(tmp_path), "--animate")
    assert r.returncode == 0, r.stderr
    assert f"wrote {tmp_path / 'landing.gif'}" in r.stdout
    t = np.loadtxt(tmp_path / "landing.csv", delimiter=",", skiprows=1, usecols=0)
    with Image.open(tmp_path / "landing.gif") as im:
        assert im.n_frames == frame_count(t[-1] - t[0], 1.0, 30.0) == 30
    # the run's parameter file is the run's: it loads back with the overrides
    p = load_params(tmp_path / "params.yaml")
    assert p.scenario.descent_rate == 1.2 and p.scenario.duration == 1.0
    assert p == load_params().with_overrides({"scenario.descent_rate_m_s": 1.2,
                                              "scenario.duration_s": 1.0})


def test_progress_bar_only_on_a_terminal():
    import io

    from rlg_nodes.commands.animate import progress_printer

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    assert progress_printer(io.StringIO()) is None  # a pipe or a log: no bar
    tty = Terminal()
    show = progress_printer(tty)
    for k in range(1, 5):
        show(k, 4)
    text = tty.getvalue()
    assert text.count("\r") == 4 and text.endswith("4/4 frames\n")
    assert "[" + "#" * 15 + "." * 15 + "] 2/4 frames" in text


def test_still_png(run_dir, tmp_path):
    out = tmp_path / "still.png"
    assert cli.main(["animate", str(run_dir), "--out", str(out), "--at", "0.1",
                     "--size", f"{SIZE[0]}x{SIZE[1]}"]) == 0
    with Image.open(out) as im:
        assert im.format == "PNG" and im.size == SIZE


@pytest.mark.parametrize("args, message", [
    (["RUN", "--out", "x.avi"], "unknown animation format '.avi': expected a file name "
     "ending in .gif or .mp4"),
    (["RUN", "--out", "x"], "unknown animation format '(no extension)'"),
    (["MISSING", "--out", "x.gif"], "not a bag directory or run directory (does not exist)"),
    (["FILE", "--out", "x.gif"], "not a bag directory or run directory (a file)"),
    (["RUN", "--out", "x.gif", "--speed", "0"], "speed 0: expected a positive number"),
    (["RUN", "--out", "x.gif", "--speed", "nan"], "speed nan: expected a positive number"),
    (["RUN", "--out", "x.gif", "--fps", "-5"], "fps -5: expected frames per second above 0"),
    (["RUN", "--out", "x.gif", "--size", "10x10"], "size 10x10: expected 64 to 8192 pixels"),
    (["RUN", "--out", "x.gif", "--label", "a", "--label", "b"], "--label given 2 labels for "
     "1 input"),
])
def test_bad_input_is_one_line_and_exit_2(run_dir, tmp_path, capsys, args, message):
    (tmp_path / "file").write_text("not a run\n")
    paths = {"RUN": str(run_dir), "MISSING": str(tmp_path / "missing"),
             "FILE": str(tmp_path / "file")}
    argv = ["animate", *(paths.get(a, a) for a in args)]
    argv = [str(tmp_path / a) if a.startswith("x") else a for a in argv]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("rlg animate: ") and message in err
    assert err.count("\n") == 1
    assert not any(tmp_path.glob("x*"))


def test_unaligned_input_without_touchdown_and_sim_animate_without_out(short_run, tmp_path,
                                                                       capsys):
    params, series, _ = short_run
    # 0.5 s of a landing that touches down at 0.83 s: nothing to align at
    short = tmp_path / "air"
    r = _rlg("sim", "--true-roll", "--duration", "0.5", "--descent-rate", "1.0", "--out",
             str(short))
    assert r.returncode == 0, r.stderr
    assert cli.main(["animate", str(short), "--out", str(tmp_path / "a.gif")]) == 2
    err = capsys.readouterr().err
    assert "air: no touchdown detected in it" in err and "--no-align" in err
    assert cli.main(["animate", str(short), "--no-align", "--fps", "4", "--size", "160x128",
                     "--out", str(tmp_path / "a.gif")]) == 0
    assert cli.main(["sim", "--animate"]) == 2
    assert "--animate writes landing.gif into the --out directory" in capsys.readouterr().err
