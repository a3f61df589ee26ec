"""``facet bench variants``: the specialised program (only the terms a scene needs) against the
uber program (every term evaluated at runtime, switched by uniforms) on the same scenes.

Scenes: one directional light with Ks = 0; one point light; 8 lights; 64 lights; depth cue on
(lights mixed directional/point where there are several). Mesh: the teapot, each shading mode.
Reported: median ms per warm frame of both (their frames alternate, so load from other processes
hits both alike), their ratio (uber / specialised) in total and in the GL part alone (draw and
read-back, without the host's post-processing of the read-back image), the compile time of
each program (``compile``: the program cache's time in glCreateProgram/link; ``cold``: the first
render's time beyond a warm one, which includes the driver's deferred JIT and the mesh upload)
and the program cache's hit rate.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

from app.bench._common import (
    add_common_args,
    describe_machine,
    format_table,
    frames_for,
    machine_info,
    time_interleaved,
    write_results,
)
from app.gpu import GLRenderer
from app.mesh import load_builtin
from app.scene import DepthCue, DirectionalLight, Material, Output, PointLight, Scene

MODES = ("flat", "gouraud", "phong")

COLUMNS = [
    ("scene", "scene", "s"),
    ("mode", "mode", "s"),
    ("variant", "specialised variant", "s"),
    ("ms_specialised", "spec ms", ".2f"),
    ("ms_uber", "uber ms", ".2f"),
    ("ratio", "uber/spec", ".2f"),
    ("gl_ratio", "gl uber/spec", ".2f"),
    ("compile_ms_specialised", "compile spec", ".1f"),
    ("compile_ms_uber", "compile uber", ".1f"),
    ("cold_ms_specialised", "cold spec", ".1f"),
    ("cold_ms_uber", "cold uber", ".1f"),
]


def _lights(count: int) -> list[Any]:
    """``count`` lights alternating directional/point around the object, total intensity ~1.2."""
    lights: list[Any] = []
    for i in range(count):
        angle = 2.399963 * i  # golden angle: spread around
        y = 1.0 - 2.0 * (i + 0.5) / count
        r = (1.0 - y * y) ** 0.5
        direction = (r * math.cos(angle), y, r * math.sin(angle) + 0.3)
        color = (1.2 / count,) * 3
        if i % 2:
            lights.append(
                PointLight(
                    position=tuple(2.5 * c for c in direction), color=color, attenuation=(1.0, 0.1, 0.02)
                )
            )
        else:
            lights.append(DirectionalLight(direction=direction, color=color))
    return lights


def scenes(size: int) -> dict[str, Scene]:
    out = Output(width=size, height=size, samples=1)
    return {
        "1 dir, Ks=0": Scene(output=out, material=Material(ks=0.0), lights=[DirectionalLight()]),
        "1 point": Scene(
            output=out, lights=[PointLight(position=(2.0, 2.0, 2.0), attenuation=(1.0, 0.1, 0.02))]
        ),
        "8 lights": Scene(output=out, lights=_lights(8)),
        "64 lights": Scene(output=out, lights=_lights(64)),
        "depth cue": Scene(output=out, depth_cue=DepthCue(color=(0.1, 0.1, 0.15), s_front=1.0, s_back=0.2)),
    }


def _first_and_compile(renderer: GLRenderer, fn) -> tuple[float, float]:
    before = renderer.programs.compile_seconds
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start, renderer.programs.compile_seconds - before


LIGHT_MIX = (1, 1, 2, 1, 3, 1, 4, 2, 8, 1, 9, 16, 2, 64, 1, 256, 5, 1024)  # counts, cycled


def light_mix(mesh: Any, renderer_backend: str | None, renders: int) -> dict[str, Any]:
    """A fresh program cache over ``renders`` scenes whose light counts cycle through LIGHT_MIX (up to
    8 of a kind compiled in, more in one storage-buffer variant): programs, hit rate, compile time."""
    renderer = GLRenderer(backend=renderer_backend)
    out = Output(width=64, height=64, samples=1)
    start = time.perf_counter()
    for i in range(renders):
        renderer.render(
            Scene(output=out, lights=_lights(LIGHT_MIX[i % len(LIGHT_MIX)])), mesh, shading="phong"
        )
    elapsed = time.perf_counter() - start
    stats = renderer.programs.stats()
    renderer.release()
    return {"renders": renders, "light_counts": sorted(set(LIGHT_MIX)), "programs": int(stats["misses"]),
            "hit_rate": stats["hit_rate"], "compile_ms": 1e3 * stats["compile_seconds"],
            "ms_per_render": 1e3 * elapsed / renders}


def run(args: argparse.Namespace) -> int:
    size = args.size or (128 if args.quick else 512)
    frames = frames_for(args)
    modes = ("phong",) if args.quick else MODES
    renderer = GLRenderer(backend=args.backend)
    machine = machine_info(renderer)
    print(f"machine: {describe_machine(machine)}")
    mesh = load_builtin(args.mesh)
    rows = []
    for name, scene in scenes(size).items():
        for mode in modes:
            spec = lambda s=scene, m=mode: renderer.render(s, mesh, shading=m)  # noqa: E731
            uber = lambda s=scene, m=mode: renderer.render(s, mesh, shading=m, uber=True)  # noqa: E731
            first_spec, compile_spec = _first_and_compile(renderer, spec)
            first_uber, compile_uber = _first_and_compile(renderer, uber)
            t_spec, t_uber = time_interleaved([spec, uber], frames)
            rows.append(
                {
                    "scene": name,
                    "mode": mode,
                    "lights": len(scene.lights),
                    "variant": t_spec.result.variant.label(),
                    "size": size,
                    "triangles": mesh.triangle_count,
                    "ms_specialised": t_spec.ms,
                    "ms_uber": t_uber.ms,
                    "ratio": t_uber.median / t_spec.median,
                    "gl_ms_specialised": t_spec.gl_median * 1e3,
                    "gl_ms_uber": t_uber.gl_median * 1e3,
                    "gl_ratio": t_uber.gl_median / t_spec.gl_median,
                    "compile_ms_specialised": compile_spec * 1e3,
                    "compile_ms_uber": compile_uber * 1e3,
                    "cold_ms_specialised": (first_spec - t_spec.median) * 1e3,
                    "cold_ms_uber": (first_uber - t_uber.median) * 1e3,
                    "frames": t_spec.frames,
                }
            )
    stats = renderer.programs.stats()
    print(format_table(rows, COLUMNS))
    compiled = int(stats["misses"])
    mean_compile = 1e3 * stats["compile_seconds"] / compiled if compiled else 0.0
    print(
        f"\nprogram cache: {compiled} programs compiled, mean {mean_compile:.1f} ms each; "
        f"{int(stats['hits'])} hits, hit rate {stats['hit_rate']:.1%}"
    )
    mix = light_mix(mesh, args.backend, 60 if args.quick else 400)
    print(
        f"light mix ({mix['renders']} renders, {len(mix['light_counts'])} light counts from 1 to 1024): "
        f"{mix['programs']} programs, hit rate {mix['hit_rate']:.1%}, "
        f"compile {mix['compile_ms']:.0f} ms in all"
    )
    settings = {"quick": args.quick, "frames": frames, "size": size, "mesh": mesh.name, "modes": list(modes)}
    paths = write_results(
        Path(args.out),
        "variants",
        machine,
        settings,
        rows,
        program_cache={**stats, "mean_compile_ms": mean_compile},
        light_mix=mix,
    )
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def register(kinds: Any) -> None:
    parser = kinds.add_parser(
        "variants",
        help="specialised vs uber shader program, compile time, cache hit rate",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_common_args(parser)
    parser.add_argument("--size", type=int, help="image side (default 512; quick 128)")
    parser.add_argument("--mesh", default="teapot", help="built-in mesh (default %(default)s)")
    parser.set_defaults(func=run)
