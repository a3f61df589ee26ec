"""GLContext.wait: the driver's glFinish through ctypes, so Python threads run while the GL works
(a batch worker's loader and writer threads keep parsing and encoding during a draw)."""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable

from app.gpu import GLRenderer
from app.mesh import load_builtin
from app.plan import build_plan
from app.scene import Output, Scene


def test_the_wait_is_the_drivers_own(renderer: GLRenderer) -> None:
    assert renderer.gl.finish_entry != 0  # EGL and OSMesa both give glFinish
    renderer.gl.wait()  # nothing pending: returns


def test_python_threads_run_while_the_gl_finishes(renderer: GLRenderer) -> None:
    mesh = load_builtin("icosphere6")  # 82k triangles at 2048², 4 samples: tens of ms on llvmpipe
    plan = build_plan(Scene(output=Output(width=2048, height=2048, samples=4)), mesh)
    renderer.frame(plan, mesh)  # compile and upload first
    counter = [0]
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            counter[0] += 1

    def progress(block: Callable[[], None]) -> tuple[float, float]:
        """(spinner increments, seconds) while ``block`` runs on this thread."""
        before, start = counter[0], time.perf_counter()
        block()
        return counter[0] - before, time.perf_counter() - start

    switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)  # a thread holding the GIL in C lets no other run for long
    thread = threading.Thread(target=spin)
    thread.start()
    try:
        free, slept = progress(lambda: time.sleep(0.05))  # the spinner's rate with the GIL free
        drawn = renderer._draw(plan, mesh)  # queued, not finished
        during, waited = progress(renderer.gl.wait)
    finally:
        stop.set()
        thread.join()
        sys.setswitchinterval(switch)
    renderer._read_bytes(drawn)
    rate = free / slept
    print(f"\nwaited {waited * 1e3:.1f} ms; the spinner ran {during / (rate * waited):.2f} of its free rate")
    # the draw was still running, so the wait had something to wait for: 82k triangles at 2048²
    # with 4 samples, 16.7 M samples shaded on two cores (1.4-4.4 s measured on a loaded 2-core
    # machine; at llvmpipe's fastest, well over 5 ms)
    assert waited > 0.005
    # The spinner ran through the wait. Held, the GIL would let it run ~0.1 ms of the wait (the
    # switch interval), < 0.02 of its free rate; released, it shares the two cores with llvmpipe's
    # threads (and, on a shared machine, with others): 0.24-0.83 of its rate measured on a loaded
    # 2-core machine, with and without a CPU hog beside it (the former bound of 0.25 was at its edge).
    assert during > 0.1 * rate * waited
