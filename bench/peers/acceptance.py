"""Issue 21's acceptance ratios of one ``facet bench peers`` run, against the validating floor.

Each target is (metric, bound, sense, sizes): Facet's value over the validating floor's
(``bench/floor.py --validate``, DESIGN §6) on the same mesh and size, at most ``bound`` for times
and memory, at least ``bound`` for batch rates. Small meshes only (the big ones have their own
targets against f3d and VTK, read from the table). Only the standard library here.
"""

from __future__ import annotations

from typing import Any

FLOOR = "floor-validate"
SMALL_TRIANGLES = 1_000_000  # rows with more triangles are the big-mesh rows
TARGETS: dict[str, tuple[float, str, tuple[int, ...] | None]] = {  # metric -> (bound, sense, sizes)
    "cold_ms": (1.15, "max", None),  # None: every size
    "cold_rss_mb": (1.10, "max", None),
    "warm_ms": (1.20, "max", (256,)),  # issue 21: warm 256² frames
    "warm_cpu_ms": (1.20, "max", (256,)),  # not the wording: the CPU behind the wall time
    "batch_j1_per_s": (0.90, "min", None),
    "batch_j2_per_s": (0.90, "min", None),
}


def ratios(document: dict[str, Any], lead: str = "facet", floor: str = FLOOR) -> list[dict[str, Any]]:
    """One entry per (metric, mesh, size) with a target: lead/floor, the bound and whether it holds."""
    meshes = document.get("meshes", {})
    value = {(r["metric"], r["mesh"], r["size"], r["runner"]): r["value"] for r in document["rows"]}
    out = []
    for (metric, mesh, size, runner), mine in value.items():
        if runner != lead or metric not in TARGETS or meshes.get(mesh, 0) > SMALL_TRIANGLES:
            continue
        theirs = value.get((metric, mesh, size, floor))
        if not theirs:
            continue
        bound, sense, sizes = TARGETS[metric]
        if sizes is not None and size not in sizes:
            continue
        ratio = mine / theirs
        out.append({"metric": metric, "mesh": mesh, "size": size, "ratio": ratio, "bound": bound,
                    "sense": sense, "holds": ratio <= bound if sense == "max" else ratio >= bound})
    return out


def report(entries: list[dict[str, Any]], lead: str = "facet", floor: str = FLOOR) -> str:
    """The entries as lines ``metric mesh size  ratio <= bound  ok|MISSED``."""
    if not entries:
        return f"acceptance: no {lead}/{floor} pairs (is {floor} among --peers?)"
    lines = [f"acceptance ({lead}/{floor}, small meshes):"]
    for e in entries:
        sign = "<=" if e["sense"] == "max" else ">="
        lines.append(f"  {e['metric']:15s} {e['mesh']:12s} {e['size']:5d}  {e['ratio']:5.2f} {sign} "
                     f"{e['bound']:.2f}  {'ok' if e['holds'] else 'MISSED'}")
    held = sum(e["holds"] for e in entries)
    lines.append(f"  {held} of {len(entries)} hold")
    return "\n".join(lines)
