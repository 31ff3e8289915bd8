"""Frames per second of `rlg animate`'s renderer and writers, on the paper's landing.

Runs the 5 s landing once (true roll), then renders its frames at the default size and
30 fps in real time (150 frames) into a GIF and an MP4 in a temporary directory, and prints
frames/s for the geometry alone, the renderer alone and each whole write.

    .venv/bin/python bench/bench_animate.py
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from rlg_sim import load_params
from rlg_sim.loop.landing import run_landing
from rlg_sim.views.animation import (
    Renderer,
    build_scene,
    frame_geometry,
    frame_times,
    gear_aspect,
    landings_for,
    write_animation,
)
from rlg_sim.views.figures import trace_from_series
from rlg_sim.views.playback import DEFAULT_SIZE


def main() -> None:
    params = load_params()
    run = run_landing(params, record=True)
    trace = trace_from_series(run.series, "paper", run.summary()["lc_trigger_s"])
    scene = build_scene(landings_for([(trace, params)], align=True), True,
                        gear_aspect(DEFAULT_SIZE))
    times = frame_times(scene, 1.0, 30.0)
    n = len(times)
    t0 = time.perf_counter()
    frames = [frame_geometry(scene, tau) for tau in times]
    geometry = time.perf_counter() - t0
    renderer = Renderer(scene, DEFAULT_SIZE)
    t0 = time.perf_counter()
    for frame in frames:
        renderer.draw(frame)
    draw = time.perf_counter() - t0
    size = f"{DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]}"
    print(f"{n} frames of {size} ({scene.duration_s:.2f} s landing, 30 fps, real time)")
    print(f"geometry (frame_geometry)   {n / geometry:8.0f} frames/s")
    print(f"renderer (Renderer.draw)    {n / draw:8.0f} frames/s")
    with tempfile.TemporaryDirectory() as tmp:
        for ext in (".gif", ".mp4"):
            path = Path(tmp) / f"landing{ext}"
            t0 = time.perf_counter()
            write_animation(scene, path, speed=1.0, fps=30.0, size=DEFAULT_SIZE)
            wall = time.perf_counter() - t0
            print(f"write {ext:<4}                  {n / wall:8.0f} frames/s "
                  f"({wall:.2f} s, {path.stat().st_size / 1024:.0f} kB)")


if __name__ == "__main__":
    main()
