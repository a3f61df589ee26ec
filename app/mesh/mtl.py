"""Wavefront MTL materials as the model's (../shared/DESIGN.md §2): an MTL material *is* the Phong
model, Ka/Kd/Ks colours and the exponent Ns.

The rule (``file_material``), per material; colours are linear floats taken as written, clipped to
[0, 1] (``Kd r`` alone is grey r; ``Kd spectral``/``Kd xyz`` are not read, with a note):

- Od = Kd / max(Kd) and kd = max(Kd), so Kd·Od is exactly the file's Kd. Where Kd is missing or
  black, Od comes from Ka the same way (kd = 0 for a black Kd; a missing Kd leaves the scene's kd).
- ka = the least-squares scalar of Ka on Od, (Ka·Od)/(Od·Od), clipped to [0, 1]: Ka·Od is exact
  whenever Ka is a multiple of Kd (Ka = Kd, Ka = 0, a grey Ka on a grey Kd); otherwise (e.g.
  Blender's Ka 1 1 1 on a coloured Kd) the ambient term takes Kd's hue, with a note, since the model
  has one object colour Od for the ambient and diffuse terms.
- Os = Ks / max(Ks), ks = max(Ks): Ks·Os is exactly the file's Ks.
- m = Ns (clipped to [0, 1e9]). **Ns below 1 with Ks > 0 has no highlight** (ks = 0, noted): with
  m < 1 the lecture's cos^m is near 1 over the whole lit side, one highlight as wide as the surface
  (MeshLab writes ``Ns 0`` with ``Ks 1``; Blender's importer maps Ns 0 to roughness 1, no visible
  highlight either).
- ``illum 0`` and ``illum 1`` have no specular term: ks = 0 (illum 0, "colour without lighting",
  is drawn lit like 1). Other illum values are drawn as 2 (Phong highlights).
- ``map_Kd`` is Od's texture (``TextureMap``: its file name, spaces kept, after the options;
  ``-o`` and ``-s`` move and scale the coordinates, ``-clamp on`` clamps them, every other option
  is skipped with its arguments, never taken as part of the name).
- ``d``/``Tr``: drawn opaque (there is no transparency). The opacity is ``d`` where given, else
  ``Tr`` is read as opaque when it is 0 (the MTL spec's transparency) or 1 (MeshLab writes
  ``Tr 1`` for opaque: its Tr is the colour's alpha); a partial opacity is noted "drawn opaque".
- ``map_Ka``: Ka follows Od's texture (the model has one Od for the ambient and diffuse terms), so
  a ``map_Ka`` naming ``map_Kd``'s file is drawn as meant; one naming another file is noted.
- Not read: ``Ke``
  (emission), ``Ni``, ``Tf``, ``sharpness``; the other texture maps (``map_Ks``,
  ``bump``, ``disp``, ``decal``, ``refl`` ...) are not sampled: noted "textures are not sampled"
  and never read.

What is not given stays None: the scene's ``Material`` fills it (app/mesh/parsed.py).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from app.mesh.colors import split_color
from app.mesh.parsed import FileMaterial
from app.mesh.references import CONTROL_IN_LINE
from app.settings import MAX_EXPONENT

TEXTURE_NOTE = "textures are not sampled"
_COLOR_KEYS = ("ka", "kd", "ks")
_MAPS = ("map_", "bump", "disp", "decal", "refl")
# map options: (fewest, most) arguments; between the two, only numbers are taken
_MAP_OPTIONS = {"-blendu": (1, 1), "-blendv": (1, 1), "-bm": (1, 1), "-boost": (1, 1), "-cc": (1, 1),
                "-clamp": (1, 1), "-imfchan": (1, 1), "-texres": (1, 1), "-type": (1, 1), "-mm": (2, 2),
                "-o": (1, 3), "-s": (1, 3), "-t": (1, 3)}
_TOKEN = re.compile(r"\s*(\S+)")


@dataclass(frozen=True)
class TextureMap:
    """A ``map_Kd`` statement: the file it names and what its options do to the coordinates."""

    name: str
    offset: tuple[float, float] = (0.0, 0.0)  # -o u v (OBJ coordinates, origin bottom-left)
    scale: tuple[float, float] = (1.0, 1.0)  # -s u v
    clamp: bool = False  # -clamp on


def _is_number(word: str) -> bool:
    try:
        return math.isfinite(float(word))
    except ValueError:
        return False


def _token(text: str) -> tuple[str, str]:
    """The first word of ``text`` and what follows it."""
    match = _TOKEN.match(text)
    return (match.group(1), text[match.end():]) if match else ("", "")


def parse_map(rest: str) -> TextureMap | None:
    """The options and the file name of a map statement (``rest``: the line after its keyword;
    the name is what follows the options, its inner spaces kept)."""
    options: dict[str, list[str]] = {}
    text = rest.strip()
    while text.startswith("-"):
        option, text = _token(text)
        fewest, most = _MAP_OPTIONS.get(option.lower(), (0, 0))
        args: list[str] = []
        while len(args) < most:
            word, after = _token(text)
            if not word or (len(args) >= fewest and not _is_number(word)):
                break
            args.append(word)
            text = after
        options[option.lower()] = args
        text = text.lstrip()
    name = text.strip()
    if not name:
        return None
    number = lambda key, i, default: (float(options[key][i]) if len(options.get(key, [])) > i  # noqa: E731
                                      and _is_number(options[key][i]) else default)
    return TextureMap(name, (number("-o", 0, 0.0), number("-o", 1, 0.0)),
                      (number("-s", 0, 1.0), number("-s", 1, 1.0)), options.get("-clamp") == ["on"])


@dataclass
class _Entry:
    """One ``newmtl`` as written: colours, Ns, illum, and whether it has texture maps."""

    name: str
    colors: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    ns: float | None = None
    dissolve: float | None = None  # d (opacity, 1 = opaque)
    transparency: float | None = None  # Tr (spec: 1 - d; MeshLab: the alpha)
    illum: int | None = None
    maps: bool = False  # other texture maps than map_Kd and map_Ka (not sampled)
    diffuse_map: TextureMap | None = None  # map_Kd
    ambient_map: TextureMap | None = None  # map_Ka: Ka follows Od's texture (map_Kd)

    @property
    def unsampled_maps(self) -> bool:
        """Whether a map is not sampled: one other than map_Kd/map_Ka, or a map_Ka of another file
        than map_Kd's (Ka·Od takes map_Kd's texels, as Kd·Od does)."""
        own_ambient = self.ambient_map is not None and (
            self.diffuse_map is None or self.ambient_map.name != self.diffuse_map.name)
        return self.maps or own_ambient


def _color(words: list[str]) -> tuple[float, float, float] | None:
    try:
        values = [float(w) for w in words[:3]]
    except ValueError:
        return None
    if len(values) == 1:
        values *= 3
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        return None
    clipped = [min(max(v, 0.0), 1.0) for v in values]
    return clipped[0], clipped[1], clipped[2]


def _number(words: list[str]) -> float | None:
    try:
        value = float(words[0])
    except (ValueError, IndexError):
        return None
    return value if math.isfinite(value) else None


def _line(entry: _Entry, key: str, words: list[str], notes: list[str], raw: str = "") -> None:
    if key in _COLOR_KEYS:
        color = _color(words) if words[:1] not in (["spectral"], ["xyz"]) else None
        if color is None:
            notes.append(f"the MTL colour '{key.capitalize()} {' '.join(words)[:40]}' of material "
                         f"{entry.name[:60]!r} is not read")
        else:
            entry.colors[key] = color
    elif key == "ns":
        entry.ns = _number(words)
    elif key in ("d", "tr"):
        setattr(entry, "dissolve" if key == "d" else "transparency", _number(words))
    elif key == "illum":
        value = _number(words)
        entry.illum = int(value) if value is not None else None
    elif key == "map_kd":
        entry.diffuse_map = parse_map(raw.strip()[len(key):])
        if entry.diffuse_map is None:
            notes.append(f"the map_Kd of material {entry.name[:60]!r} names no file")
    elif key == "map_ka":
        entry.ambient_map = parse_map(raw.strip()[len(key):])
    elif key.startswith(_MAPS):
        entry.maps = True


def parse_mtl(text: str) -> tuple[dict[str, _Entry], list[str]]:
    """The materials of an MTL file by name (the first definition of a name wins), and notes.

    Lines end at LF (CR LF too); a line with any other control character in it (a lone CR, NUL,
    U+2028...: ``newmtl red\\rmap_Kd tex.png``) is not read, with one note for the file, so that
    no name or texture reference carries one."""
    entries: dict[str, _Entry] = {}
    notes: list[str] = []
    entry: _Entry | None = None
    refused: list[str] = []
    for raw in text.split("\n"):
        raw = raw.removesuffix("\r")
        if CONTROL_IN_LINE.search(raw):
            refused.append(raw)
            if raw.lstrip(" \t").lower().startswith("newmtl"):
                entry = None  # what follows a refused material belongs to none
            continue
        words = raw.split("#", 1)[0].split()
        if len(words) < 2:
            continue
        key = words[0].lower()
        if key == "newmtl":
            name = " ".join(words[1:])  # as trimesh names it
            entry = None if name in entries else entries.setdefault(name, _Entry(name))
        elif entry is not None:
            _line(entry, key, words[1:], notes, raw.split("#", 1)[0])
    if refused:
        notes.append(f"{len(refused)} line(s) of the MTL contain control characters and are not read "
                     f"(the first: {refused[0][:60]!r})")
    return entries, notes


def is_opaque(entry: _Entry) -> bool:
    """Whether the material means to be opaque: ``d`` 1 where given, else ``Tr`` 0 or 1 (the spec's
    transparency 0, or MeshLab's alpha 1), or neither written."""
    if entry.dissolve is not None:
        return entry.dissolve >= 1.0
    return entry.transparency is None or entry.transparency <= 0.0 or entry.transparency >= 1.0


def _specular(entry: _Entry, notes: list[str]) -> tuple[float | None, tuple[float, float, float] | None]:
    """ks and Os: none for ``illum`` 0/1, and none for Ns < 1 with Ks > 0 (noted)."""
    ks_rgb = entry.colors.get("ks")
    ks, os_ = split_color(ks_rgb) if ks_rgb is not None else (None, None)
    if entry.illum in (0, 1):
        return 0.0, None
    if entry.ns is not None and entry.ns < 1.0 and ks is not None and ks > 0.0:
        notes.append(f"material {entry.name[:60]!r} has Ns {entry.ns:g} below 1 with Ks > 0 (the whole lit "
                     "side would be one highlight): drawn without a highlight")
        return 0.0, None
    return ks, os_


def file_material(entry: _Entry, notes: list[str]) -> FileMaterial:
    """One MTL material as the model's fields, by the rule in the module docstring."""
    ka_rgb, kd_rgb = entry.colors.get("ka"), entry.colors.get("kd")
    kd, od = split_color(kd_rgb) if kd_rgb is not None else (None, None)
    if od is None and ka_rgb is not None:
        _, od = split_color(ka_rgb)
    ka = None
    if ka_rgb is not None:
        a = np.asarray(ka_rgb)
        if od is None:
            ka = float(a.max())
        else:
            o = np.asarray(od)
            ka = float(np.clip(a @ o / (o @ o), 0.0, 1.0))
            if not np.allclose(ka * o, a, rtol=0.0, atol=1e-6):
                notes.append(f"the ambient colour Ka of material {entry.name[:60]!r} is not a multiple of "
                             "its Kd: the ambient term takes Kd's hue")
    ks, os_ = _specular(entry, notes)
    if not is_opaque(entry):
        notes.append(f"material {entry.name[:60]!r} is partly transparent (d {entry.dissolve}, Tr "
                     f"{entry.transparency}): drawn opaque")
    m = None if entry.ns is None else min(max(entry.ns, 0.0), MAX_EXPONENT)
    return FileMaterial(entry.name, diffuse_color=od, specular_color=os_, ka=ka, kd=kd, ks=ks, m=m)
