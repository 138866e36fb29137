"""Time of "Match again" for one part of the bundled demo, as the app runs it.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_rematch.py [--cache /tmp/demo_match.pkl]
        [--part 1 2 3] [--repeat 1] [--fast] [--pins N]

First the whole demo is matched once as the app does (a solver child process, the default
config or ``--fast`` = ``fast_test_config``; its :class:`~spfc_gui.solver_process.RunOutput`,
warm start included, is pickled to ``--cache`` and read from there next time). Then every
``--part`` (1-based) is re-matched from that result through the same solver child path as
the app's "Match again" (a spare child spawned after the last run and ready, as the app
keeps one; ``--no-spare``: the child starts at the click): the seconds from the click to the
re-matched part's final result (the ``done`` snapshot), to the end of the evaluation against
the ground truth (``finished``), the child's own wall time of the re-match and its CPU
seconds, with the load average. ``--in-process`` also times
:func:`spfc_core.rematch.rematch_part` alone, in this process (wall and CPU seconds).
``--pins N``: the re-matched part gets ``N`` pins from its ground truth
(:func:`spfc_core.pins.simulate_pins`), a changed part; without, nothing changed (a steady
re-match).
"""

from __future__ import annotations

import argparse
import os
import pickle
import resource
import sys
import time
from pathlib import Path

# this checkout's code (a worktree's too), in the solver child as well (it gets this sys.path)
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def _load_or_match(cache: Path | None, fast: bool):
    from spfc_core.config import MatchConfig
    from spfc_core.demo import load_demo
    from spfc_core.pipeline import fast_test_config
    from spfc_gui.solver_process import SolverProcess, make_job

    problem = load_demo()
    config = fast_test_config() if fast else MatchConfig()
    if cache is not None and cache.is_file():
        with cache.open("rb") as fh:
            output = pickle.load(fh)
        if output.result.config == config:
            return problem, config, output
    t0 = time.perf_counter()
    proc = SolverProcess(make_job(problem.full, problem.parts, config, problem.gts))
    proc.start()
    output = _pump(proc)["output"]
    print(f"whole match (child): {time.perf_counter() - t0:.1f} s")
    if cache is not None:
        with cache.open("wb") as fh:
            pickle.dump(output, fh, protocol=pickle.HIGHEST_PROTOCOL)
    return problem, config, output


def _pump(proc, t_click: float | None = None) -> dict:
    """Messages of a child until its final one: the times of ``done`` and ``finished`` after
    ``t_click`` (the child's start by default)."""
    out: dict = {}
    t_click = proc.t_start if t_click is None else t_click
    try:
        while True:
            msg = proc.get(600)
            if msg is None:
                raise SystemExit("error: the solver child did not answer for 600 s")
            now = time.perf_counter() - t_click
            if msg[0] == "snapshot" and msg[1].stage == "done":
                out["done_s"] = now
            elif msg[0] == "started":
                out["startup_cpu_s"] = msg[1]["cpu_s"]
            elif msg[0] == "stats":
                out["child_wall_s"] = msg[1]["wall_s"]
                out["child_cpu_s"] = msg[1]["cpu_s"]
            elif msg[0] == "finished":
                out.update(finished_s=now, output=msg[1])
                return out
            elif msg[0] in ("failed", "cancelled", "eof"):
                raise SystemExit(f"error: the solver child ended with {msg}")
    finally:
        proc.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cache", type=Path, default=None)
    ap.add_argument("--part", type=int, nargs="*", default=None, help="1-based parts")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--fast", action="store_true", help="fast_test_config")
    ap.add_argument("--in-process", action="store_true")
    ap.add_argument("--no-spare", action="store_true", help="start the child at the click")
    ap.add_argument("--pins", type=int, default=0, help="pins on the re-matched part")
    args = ap.parse_args()

    from spfc_core.pins import simulate_pins
    from spfc_core.rematch import rematch_part
    from spfc_gui.rematch_run import rematch_entry
    from spfc_gui.solver_process import SolverProcess, make_job

    problem, config, output = _load_or_match(args.cache, args.fast)
    result = output.result
    if result.warm_start is None:
        raise SystemExit("error: the match kept no warm start")
    parts = args.part or list(range(1, len(problem.parts) + 1))
    all_pins = simulate_pins(
        problem.full, problem.parts, [g.vertex_map for g in problem.gts], args.pins
    )
    print(
        f"demo: full {problem.full.n_vertices} vertices, parts "
        f"{[p.n_vertices for p in problem.parts]}; config {'fast' if args.fast else 'default'}"
    )
    for part in parts:
        i = part - 1
        pins = [p for p in all_pins if p.part == i]
        for _ in range(args.repeat):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            entry = rematch_entry(i, result, output.evaluation)
            job = make_job(
                problem.full, problem.parts, config, problem.gts, pins=pins, rematch=entry
            )
            proc = SolverProcess()
            t_click, startup_cpu = None, 0.0
            if not args.no_spare:  # as the app: a spare child spawned after the last run
                proc.spawn()
                started = proc.get(600)
                if started is None or started[0] != "started":
                    raise SystemExit("error: the spare solver child did not start")
                startup_cpu = started[1]["cpu_s"]
                t_click = time.perf_counter()
            proc.start(job)
            times = _pump(proc, t_click)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
            new = times["output"].result
            iou = [e.iou if e is not None else float("nan") for e in times["output"].evaluation]
            print(
                f"part {part} ({problem.parts[i].name}, {len(pins)} pins): click -> final result "
                f"{times['done_s']:.2f} s, -> evaluated {times['finished_s']:.2f} s; "
                f"child wall {times['child_wall_s']:.2f} s, child CPU {cpu:.2f} s "
                f"({times['child_cpu_s'] - times.get('startup_cpu_s', startup_cpu):.2f} s "
                "after its start-up); "
                f"re-match itself {new.timings['total']:.2f} s; IoU {iou[i]:.3f} "
                f"(before {output.evaluation[i].iou:.3f}); "
                f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}"
            )
            if args.in_process:
                t0, c0 = time.perf_counter(), time.process_time()
                rematch_part(problem.full, problem.parts, result, i, config, pins=pins)
                print(
                    f"  in-process rematch_part: {time.perf_counter() - t0:.2f} s wall, "
                    f"{time.process_time() - c0:.2f} s CPU"
                )


if __name__ == "__main__":
    main()
