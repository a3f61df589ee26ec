"""Objects' colours from a slicer's own metadata in a 3MF package, where the layout is documented by
the slicer's source (app/mesh/threemf.py applies them to objects without a 3MF material):

- Bambu Studio / OrcaSlicer: ``Metadata/model_settings.config`` (XML) gives each build object
  (``<object id>``, the root model's object id) an ``extruder`` and each of its parts
  (``<part id>``, the object id a component of it names) its own; ``Metadata/project_settings.config``
  (JSON) lists ``filament_colour`` ["#RRGGBB", ...], extruder n taking entry n (from 1).
- PrusaSlicer: ``Metadata/Slic3r_PE_model.config`` (XML) gives each object (``<object id>``) an
  ``extruder`` (0: the first); ``Metadata/Slic3r_PE.config`` holds ``; filament_colour = #..;#..``.
  Per-volume extruders (triangle ranges of one object) are not read (noted).

A part is named after the object (or the part) as the slicer names it. The files are read under
the package's bounds (``MAX_CONFIG_BYTES`` each) and parsed as defused XML or JSON; an unreadable
config is a note, not a refusal (the geometry stands without it).
"""

from __future__ import annotations

import json
import re
import zipfile
from typing import Any

from app.common.errors import MeshError
from app.mesh import threemf_package as safe
from app.mesh.parsed import FileMaterial

MAX_CONFIG_BYTES = 4 * 1024 * 1024
BAMBU_MODEL, BAMBU_PROJECT = "metadata/model_settings.config", "metadata/project_settings.config"
PRUSA_MODEL, PRUSA_PROJECT = "metadata/slic3r_pe_model.config", "metadata/slic3r_pe.config"
_PRUSA_COLOURS = re.compile(r"^; filament_colour = (.*)$", re.M)


def _read(package: zipfile.ZipFile, key: str) -> bytes | None:
    try:
        info = safe.find_part(package, key)
    except MeshError:
        return None
    return b"".join(safe.read_part(package, info, MAX_CONFIG_BYTES))


class _Settings:
    """expat handlers: object id -> (name, extruder) and (object id, part id) -> (name, extruder)."""

    def __init__(self) -> None:
        self.objects: dict[int, list[Any]] = {}
        self.parts: dict[tuple[int, int], list[Any]] = {}
        self.current: list[Any] | None = None
        self.object_id: int | None = None

    def bind(self, parser: Any) -> None:
        parser.StartElementHandler, parser.EndElementHandler = self.start, self.end

    def start(self, tag: str, a: dict[str, str]) -> None:
        if tag == "object" and "id" in a:
            self.object_id = safe.integer(a["id"], "slicer object id", 1)
            self.current = self.objects.setdefault(self.object_id, [None, None])
        elif tag == "part" and "id" in a and self.object_id is not None:
            key = (self.object_id, safe.integer(a["id"], "slicer part id", 1))
            self.current = self.parts.setdefault(key, [None, None])
        elif tag == "metadata" and self.current is not None and a.get("type", "object") != "volume":
            if a.get("key") == "name":
                self.current[0] = a.get("value", "")[:200] or None
            elif a.get("key") == "extruder":
                self.current[1] = safe.integer(a.get("value", "0"), "slicer extruder")

    def end(self, tag: str) -> None:
        if tag == "object":
            self.current, self.object_id = None, None
        elif tag == "part" and self.object_id is not None:
            self.current = self.objects[self.object_id]


def _colours(package: zipfile.ZipFile, bambu: bool) -> list[tuple[float, float, float]]:
    data = _read(package, BAMBU_PROJECT if bambu else PRUSA_PROJECT)
    if data is None:
        return []
    if bambu:
        listed = json.loads(data).get("filament_colour", [])
    else:
        found = _PRUSA_COLOURS.search(data.decode("utf-8", "replace"))
        listed = found.group(1).split(";") if found else []
    return [safe.srgb_color(str(text))[0] for text in listed if str(text).strip()]


def slicer_materials(package: zipfile.ZipFile, reader: Any) -> dict[int, FileMaterial]:
    """Object key (``ModelReader.key``) -> its slicer colour, for the objects the build places."""
    bambu = _read(package, BAMBU_MODEL)
    config = bambu if bambu is not None else _read(package, PRUSA_MODEL)
    if config is None:
        return {}
    settings = _Settings()
    try:
        safe.parse_xml(iter([config]), "slicer settings", settings.bind)
        colours = _colours(package, bambu is not None)
    except (MeshError, ValueError, AttributeError) as exc:
        reader.notes[f"the slicer's colour settings could not be read ({str(exc)[:80]})"] = None
        return {}
    if not colours:
        return {}
    if bambu is None:
        reader.notes["per-volume extruders (PrusaSlicer) are not read"] = None
    out: dict[int, FileMaterial] = {}
    for oid, (name, extruder) in settings.objects.items():
        obj = reader.objects.get(oid)
        if obj is None:
            continue
        targets = [(oid, name, extruder)] + [
            (cid, *_part_setting(settings, reader, oid, cid, name, extruder)) for cid, _ in obj.components]
        for key, label, chosen in targets:
            index = max(1, chosen or 1) - 1
            if index < len(colours):
                out.setdefault(key, FileMaterial(label or f"object {oid}", colours[index]))
    return out


def _part_setting(settings: _Settings, reader: Any, oid: int, cid: int, name: str | None,
                  extruder: int | None) -> tuple[str | None, int | None]:
    """A component's own name and extruder (Bambu ``<part id>`` = the id it has in its part)."""
    raw = reader.names.get(cid, ("", cid))[1]
    part_name, part_extruder = settings.parts.get((oid, raw), [None, None])
    return part_name or name, part_extruder or extruder
