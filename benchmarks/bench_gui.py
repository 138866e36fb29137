"""GUI frame time and history memory (and, with ``--match``, GUI-thread blocking during a run).

Usage (needs a display; on a headless machine wrap it)::

    xvfb-run -a -s "-screen 0 1600x1200x24" python benchmarks/bench_gui.py [--frames 300]
    xvfb-run -a -s "-screen 0 1600x1200x24" python benchmarks/bench_gui.py --match

Default: a 10,242-vertex icosphere (full) and 3 caps of it (parts), a history of ``--frames``
η frames (3 parts × n_full, float16) plus 20 ZoomOut map frames, then the time of one
animation frame in each mode (η; colour transfer; texture transfer), as shown by the app's
:class:`~spfc_gui._qt.display.Display` with rendering included (median over ``--repeat`` frames).
``--no-culling`` turns off the back-face culling of closed shapes (the full view) for an A/B.
``--views native|opengl`` picks the 3D views' widget (``SPFC_GUI_VIEWS``; default: the app's).

A frame is timed until its pixels are on the X server: the frame is drawn
(:meth:`~spfc_gui._qt.display.Display.show_frame`), Qt's pending events run (``processEvents``:
for ``opengl`` views the paint that blits VTK's framebuffer and composites the whole window,
whose buffer swap sends the image), then ``XSync`` on each native view's own X connection
(returns once the X server has handled VTK's swap, which on Mesa's software GL is an image
upload after the render finished) and a 1-pixel ``QScreen.grabWindow`` (a round trip on Qt's
X connection: every earlier request of Qt's, the composited window included, is done).

``--match`` runs the real pipeline on the bundled demo (``fast_test_config``) as the app does
(a solver child process driven by the worker thread; ``--in-process`` runs it in the worker
thread, the old way) and reports the gaps of a 5 ms GUI-thread heartbeat timer (the longest
time the GUI thread was blocked), the time from the Match click to the first solver snapshot
and to the first η frame shown, the child's start-up time, and the time from a cancel to the
worker's end (``--cancel-after S``: cancel S seconds after the first η frame instead).
``--gaps`` lists every gap longer than ``--gap-ms`` (100) with the GUI thread's and the GUI
process's CPU time in it, the garbage collections over 10 ms, and the duration of each step
of showing the end of the run (:class:`~spfc_gui._qt.steps.StepQueue`, one per event-loop turn).
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import time
from pathlib import Path

import numpy as np

os.environ.pop("PYVISTA_OFF_SCREEN", None)
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def _problem(subdivisions: int):
    import trimesh

    from spfc_core import Shape

    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    full = Shape.from_arrays(m.vertices, m.faces, name="sphere")
    z = full.vertices[:, 2]
    parts = [
        full.submesh(mask, name=f"cap_{i}")[0]
        for i, mask in enumerate([z > 0.5, z < -0.5, np.abs(full.vertices[:, 0]) > 0.8])
    ]
    return full, parts


def _window(full, parts, settings_path: str):
    from PySide6.QtCore import QSettings
    from PySide6.QtWidgets import QApplication

    from spfc_gui._qt.main_window import MainWindow
    from spfc_gui.components import ProblemModel

    app = QApplication.instance() or QApplication([])
    model = ProblemModel()
    model.set_problem(full, parts)
    window = MainWindow(model, settings=QSettings(settings_path, QSettings.Format.IniFormat))
    window.show()
    for _ in range(50):
        app.processEvents()
        time.sleep(0.01)
    window.render_all()
    return app, window


def _fill_history(window, full, parts, n_frames: int) -> None:
    rng = np.random.default_rng(0)
    m, n = len(parts), full.n_vertices
    base = rng.random((m + 1, n)).astype(np.float32)
    for t in range(n_frames):
        w = np.roll(base, t, axis=1)
        window.history.add_eta("z-step", f"frame {t}", w / w.sum(axis=0))
    for s in range(20):
        maps = [rng.integers(0, n, p.n_vertices) for p in parts]
        window.history.add_map("zoomout", f"step {s}", maps)


def _on_screen(app, window) -> None:
    """Return once what was drawn is on the X server (see the module docstring)."""
    from spfc_gui._qt.native_view import x_sync

    app.processEvents()
    displays = {v.plotter.x_display_address() for v in window.shape_views if v.native}
    for address in displays - {None}:
        x_sync(address)
    window.screen().grabWindow(window.winId(), 0, 0, 1, 1)


def _time_frames(app, window, indices, repeat: int) -> str:
    """Median ms of one frame: colours + VTK render, and until the pixels are on screen."""
    render, total = [], []
    for i in range(repeat):
        idx = indices[i % len(indices)]
        t0 = time.perf_counter()
        window.display.show_frame(window.history, idx)
        t1 = time.perf_counter()
        _on_screen(app, window)
        t2 = time.perf_counter()
        render.append(t1 - t0)
        total.append(t2 - t0)
    return (
        f"{np.median(render) * 1e3:6.1f} ms  (until on screen: {np.median(total) * 1e3:6.1f} ms, "
        f"p90 {np.percentile(total, 90) * 1e3:6.1f} ms)"
    )


def bench_frames(args) -> None:
    full, parts = _problem(args.subdivisions)
    app, window = _window(full, parts, args.settings)
    if args.no_culling:  # the views before back-face culling of closed shapes
        for view in window.shape_views:
            view.plotter.actors["shape"].prop.culling = "none"
    print(
        f"views: {window.full_view.backend}; back-face culling: "
        f"{[v.culling and not args.no_culling for v in window.shape_views]}"
    )
    _fill_history(window, full, parts, args.frames)
    h = window.history
    eta_idx = [i for i in range(len(h)) if not h[i].is_map]
    map_idx = [i for i in range(len(h)) if h[i].is_map]
    eta_bytes = sum(h[i].nbytes for i in eta_idx)
    print(
        f"full {full.n_vertices} vertices, parts {[p.n_vertices for p in parts]}, "
        f"view {window.full_view.plotter.width()}x{window.full_view.plotter.height()} px"
    )
    print(
        f"history: {len(h)} frames ({len(eta_idx)} eta, {len(map_idx)} map), "
        f"{h.nbytes / 2**20:.1f} MiB total, eta frames {eta_bytes / 2**20:.1f} MiB "
        f"({eta_bytes / len(eta_idx) / 1024:.0f} KiB/frame, float16), "
        f"max_frames={h.max_frames}"
    )
    print(f"eta frame (full view only):       {_time_frames(app, window, eta_idx, args.repeat)}")
    window.display.transfer = "colour"
    print(f"colour transfer frame (4 views):  {_time_frames(app, window, map_idx, args.repeat)}")
    window.display.transfer = "texture"
    print(f"texture transfer frame (4 views): {_time_frames(app, window, map_idx, args.repeat)}")
    window.close()


def bench_match(args) -> None:
    from PySide6.QtCore import Qt, QTimer

    from spfc_core.datasets import load_ground_truth
    from spfc_core.demo import demo_paths
    from spfc_core.pipeline import fast_test_config
    from spfc_gui.components import load_shapes

    full_p, part_ps, gt_ps = demo_paths()
    shapes, _ = load_shapes([full_p, *part_ps])
    app, window = _window(shapes[0], shapes[1:], args.settings)
    window.params._base = fast_test_config()
    window.params.reset_defaults()
    for i, (gt_p, part) in enumerate(zip(gt_ps, shapes[1:], strict=True)):
        window.model.set_ground_truth(i, load_ground_truth(gt_p, shapes[0], part))
    gaps, last = [], [time.perf_counter(), time.thread_time(), time.process_time()]
    long_gaps: list[tuple] = []  # (end time, gap, GUI-thread CPU, process CPU, last stage)
    stage = ["start"]

    def beat() -> None:
        now, cpu, proc = time.perf_counter(), time.thread_time(), time.process_time()
        gaps.append(now - last[0])
        if gaps[-1] > args.gap_ms / 1e3 and len(gaps) > 1:
            long_gaps.append((now, gaps[-1], cpu - last[1], proc - last[2], stage[0]))
        last[:] = [now, cpu, proc]

    timer = QTimer()
    timer.setInterval(5)
    timer.timeout.connect(beat)
    collections: list[tuple] = []  # (end time, generation, seconds) of slow garbage collections
    gc_start = [0.0]

    def on_gc(phase: str, info: dict) -> None:
        if phase == "start":
            gc_start[0] = time.perf_counter()
        elif time.perf_counter() - gc_start[0] > 0.01:
            collections.append(
                (time.perf_counter(), info["generation"], time.perf_counter() - gc_start[0])
            )

    gc.callbacks.append(on_gc)
    ended = []
    window.run_ended.connect(ended.append)
    if args.in_process:
        import functools

        import spfc_gui._qt.run_controller as mw

        mw.MatchWorker = functools.partial(mw.MatchWorker, in_process=True)
    first: dict[str, float] = {}

    def on_snapshot(snap) -> None:  # GUI thread (queued), as the window sees it
        now = time.perf_counter()
        stage[0] = snap.stage
        first.setdefault("snapshot", now)
        if snap.eta is not None:
            first.setdefault("eta", now)

    t0 = time.perf_counter()
    window.start_match()
    worker = window.worker
    worker.snapshot.connect(on_snapshot)
    cancelled_at, done_at = [], []
    worker.done.connect(
        lambda: done_at.append(time.perf_counter()), Qt.ConnectionType.DirectConnection
    )
    timer.start()
    while not ended:
        app.processEvents()
        if args.cancel_after is not None and not cancelled_at and "eta" in first:
            if time.perf_counter() - first["eta"] >= args.cancel_after:
                cancelled_at.append(time.perf_counter())
                window.cancel_match()
        time.sleep(0.001)
    timer.stop()
    g = np.array(gaps[1:]) * 1e3
    mode = "in the worker thread" if args.in_process else "in a child process"
    mode += f", {window.full_view.backend} views"
    print(
        f"match on the demo {mode} ({ended[0]}) in {time.perf_counter() - t0:.1f} s, "
        f"{len(window.history)} frames recorded"
    )
    print(
        f"GUI heartbeat gaps: median {np.median(g):.1f} ms, p99 {np.percentile(g, 99):.1f} ms, "
        f"max {g.max():.1f} ms, {int((g > 100).sum())} gaps > 100 ms"
    )
    info = worker.child_info
    startup = f", child start-up {info['startup_s']:.2f} s" if "startup_s" in info else ""
    print(
        f"Match click -> first solver snapshot {first.get('snapshot', np.nan) - t0:.2f} s, "
        f"-> first eta frame {first.get('eta', np.nan) - t0:.2f} s{startup}"
    )
    if "snapshots_in" in info:
        print(
            f"child: {info['snapshots_in']} snapshots, {info['snapshots_out']} sent after "
            f"throttling, GUI modules loaded {info['gui_modules']}, "
            f"max RSS {info.get('max_rss_mib', np.nan):.0f} MiB"
        )
    if cancelled_at:
        print(f"cancel -> worker done {done_at[0] - cancelled_at[0]:.2f} s")
    if args.gaps:
        for end, gap, cpu, proc, st in long_gaps:
            print(
                f"  gap {gap * 1e3:6.0f} ms ending at {end - t0:6.2f} s: GUI thread CPU "
                f"{cpu * 1e3:4.0f} ms, GUI process CPU {proc * 1e3:4.0f} ms (stage {st})"
            )
        for end, gen, dt in collections:
            print(
                f"  garbage collection (generation {gen}) {dt * 1e3:5.0f} ms "
                f"ending at {end - t0:6.2f} s"
            )
        steps = ", ".join(f"{name} {dt * 1e3:.0f}" for name, dt in window.steps.timings)
        print(f"  steps showing the end of the run (ms): {steps}")
    window.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--subdivisions", type=int, default=5, help="icosphere level (5: 10k)")
    parser.add_argument("--repeat", type=int, default=40)
    parser.add_argument("--match", action="store_true")
    parser.add_argument("--no-culling", action="store_true", help="frames without culling")
    parser.add_argument("--in-process", action="store_true", help="--match in the worker thread")
    parser.add_argument("--cancel-after", type=float, default=None, help="--match: cancel")
    parser.add_argument("--gaps", action="store_true", help="--match: list the long gaps")
    parser.add_argument("--gap-ms", type=float, default=100.0, help="--gaps: list gaps > this")
    parser.add_argument("--settings", default="/tmp/spfc_bench_gui_settings.ini")
    parser.add_argument("--views", choices=("native", "opengl"), help="3D view widget")
    args = parser.parse_args()
    if args.views:
        os.environ["SPFC_GUI_VIEWS"] = args.views
    if args.match:
        bench_match(args)
    else:
        bench_frames(args)


if __name__ == "__main__":
    main()
