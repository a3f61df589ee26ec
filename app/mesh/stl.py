"""Binary STL straight from its bytes with numpy, with the colours two conventions keep in each
facet's 16-bit "attribute byte count" (ASCII STL has none; it is read by trimesh).

- VisCAM / SolidView (the default): bit 15 set means the facet has a colour, bits 10–14 red,
  5–9 green, 0–4 blue (5 bits each). Facets without bit 15 take the scene's material (part "scene");
  a file with no such facet has no materials.
- Materialise Magics (the 80-byte header contains ``COLOR=`` and four bytes R, G, B, A): the whole
  part's colour; a facet with bit 15 *clear* has its own colour, in the opposite order (bits 0–4
  red, 5–9 green, 10–14 blue); one with bit 15 set takes the part's colour. The header's
  ``MATERIAL=`` (diffuse/specular/ambient colours) is not read (noted).

Channels are sRGB (5-bit values c/31, header bytes c/255), converted to linear (app/mesh/colors.py).
"""

from __future__ import annotations

import numpy as np

from app.mesh.colors import color_parts, srgb_to_linear
from app.mesh.parsed import ParsedMesh

STL_RECORD = np.dtype([("normal", "<f4", (3,)), ("corners", "<f4", (3, 3)), ("attributes", "<u2")])
VALID_BIT = 0x8000


def _five_bits(attributes: np.ndarray, shifts: tuple[int, int, int]) -> np.ndarray:
    a = attributes.astype(np.int64)
    return np.stack([(a >> s) & 31 for s in shifts], axis=1) / 31.0


def _colors(mesh: ParsedMesh, header: bytes, attributes: np.ndarray) -> None:
    at = header.find(b"COLOR=")
    if 0 <= at <= len(header) - 10:  # Materialise Magics
        part = srgb_to_linear(np.frombuffer(header, np.uint8, 3, at + 6) / 255.0)
        own = (attributes & VALID_BIT) == 0
        faces = np.where(own[:, None], srgb_to_linear(_five_bits(attributes, (0, 5, 10))), part)
        if b"MATERIAL=" in header:
            mesh.notes.append("the STL header's MATERIAL= (Materialise Magics) is not read; its COLOR= is")
        color_parts(mesh, np.repeat(faces[:, None, :], 3, axis=1))
        return
    valid = (attributes & VALID_BIT) != 0
    if valid.any():  # VisCAM / SolidView
        faces = srgb_to_linear(_five_bits(attributes, (10, 5, 0)))
        color_parts(mesh, np.repeat(faces[:, None, :], 3, axis=1), valid)


def read_binary_stl(data: bytes, count: int) -> ParsedMesh:
    """A well-formed binary STL (what trimesh's loader does with process=False, without importing
    trimesh): one vertex per corner, faces in order; colours by the conventions above.

    The corners stay float32, as stored (one copy out of the 50-byte records, 36 bytes per
    triangle, no Python per triangle): the loader merges them exactly on their bit patterns and
    makes float64 only of the merged vertices (app/mesh/load.py)."""
    records = np.frombuffer(data, dtype=STL_RECORD, count=count, offset=84)
    faces = np.arange(3 * count, dtype=np.int64).reshape(-1, 3)
    mesh = ParsedMesh(records["corners"].reshape(-1, 3), faces)
    _colors(mesh, data[:80], records["attributes"])
    return mesh
