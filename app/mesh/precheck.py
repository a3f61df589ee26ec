"""What an untrusted mesh file may claim, checked before any parser runs (app/mesh/load.py calls
``precheck``): header counts against the file's size and the triangle limit, OBJ face lines and
material paths, and the whole structure of a glTF/GLB document (buffers, views, accessors, the node
tree, instancing). A parser never gets the chance to allocate what a header merely claims, follow a
reference out of the upload, or walk a cyclic or exponential node graph.

References to other files (an OBJ's ``mtllib``, a glTF buffer's ``uri``): with ``siblings=None``
the file must be self-contained (a glTF buffer naming a file is refused, an OBJ naming a material
file outside the upload is refused); with a mapping (the files beside the mesh, by the names the
mesh uses: app/mesh/siblings.py) a buffer must be a plain relative name that the mapping holds, and
MTL names are the loader's business (a bad one is ignored with a note). A GLB's chunks are read as
trimesh reads them: the BIN chunk follows the JSON chunk's declared length, padded or not.
3MF packages are judged by their own reader (app/mesh/threemf_package.py), STEP/IGES/BREP files by
the CAD reader's check (app/mesh/cad_check.py, before OpenCascade runs).

Every refusal is a ``MeshError`` (app/common/errors.py): one clear line, and an HTTP status.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Mapping

from app.common.errors import MeshError
from app.mesh import references
from app.mesh.gltf_check import GltfParts, check_gltf

MAX_OBJ_FACE_LINE = 65_536  # bytes in one OBJ face line (~8,000 vertices)

_PLY_BYTES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2,
              "uint16": 2, "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4,
              "double": 8, "float64": 8}


def binary_stl_count(data: bytes) -> int | None:
    """Triangle count of a well-formed binary STL, else None."""
    if len(data) >= 84:
        n = int.from_bytes(data[80:84], "little")
        if len(data) == 84 + 50 * n:
            return n
    return None


def _over(count: int, what: str, max_triangles: int) -> None:
    if count > max_triangles:
        raise MeshError(f"the mesh has {count} {what}, more than the limit of {max_triangles} triangles", 413)


# ------------------------------------------------------------------------------ text and PLY formats

_OBJ_ZERO_INDEX = re.compile(rb"(?m)^[ \t]*f[ \t][^\n#]*?(?<![^ \t])-?0+(?=[/ \t\r\n]|$)")
# a face line begins after LF or a lone CR (a CR-only file is one line to trimesh) and is refused
# once MAX_OBJ_FACE_LINE bytes of it are seen, however long it goes on
_OBJ_LONG_FACE = re.compile(rb"[\n\r][ \t]*f[ \t][^\n]{%d}" % MAX_OBJ_FACE_LINE)


def _check_obj(data: bytes, max_triangles: int, self_contained: bool) -> None:
    head = b"\n" + data[: MAX_OBJ_FACE_LINE + 64]  # the first line has no line end before it
    if _OBJ_LONG_FACE.match(head) or _OBJ_LONG_FACE.search(data):  # first: other patterns would crawl
        raise MeshError(f"an OBJ face line is longer than {MAX_OBJ_FACE_LINE} bytes, over the limit", 413)
    if _OBJ_ZERO_INDEX.search(data):
        raise MeshError("a face refers to vertex index 0; OBJ indices start at 1")
    _over(data.count(b"\nf ") + data.count(b"\nf\t"), "faces", max_triangles)
    for line in references.directive_lines(data, b"mtllib") if self_contained else ():
        for name in line.decode("latin-1").split():
            if name.startswith(("/", "\\", "~")) or ":" in name or ".." in re.split(r"[/\\]", name):
                raise MeshError(f"the OBJ names a material file outside the upload ({name[:60]!r})")


def _ply_elements(header: str) -> list[tuple[str, int, int, bool]]:
    """(name, count, least bytes per record in binary, has a list property) per element."""
    elements: list[tuple[str, int, int, bool]] = []
    for line in header.splitlines():
        words = line.split()
        if len(words) >= 3 and words[0] == "element" and words[1:3] and words[2].isdigit():
            elements.append((words[1], int(words[2]), 0, False))
        elif len(words) >= 3 and words[0] == "property" and elements:
            name, count, size, listed = elements[-1]
            if words[1] == "list":
                size, listed = size + _PLY_BYTES.get(words[2], 1), True
            else:
                size += _PLY_BYTES.get(words[1], 1)
            elements[-1] = (name, count, size, listed)
    return elements


def _check_ply(data: bytes, max_triangles: int) -> None:
    end = data.find(b"end_header")
    if end < 0:
        return  # the parser says what is wrong
    header = data[:end].decode("latin-1")
    body = len(data) - end - len(b"end_header\n")
    ascii_body = "format ascii" in header
    for name, count, size, _listed in _ply_elements(header):
        if name == "face":
            _over(count, "faces", max_triangles)
        least = 2 if ascii_body else max(size, 1)  # ASCII: a digit and a separator per record at least
        if count * least > body:
            raise MeshError(
                f"the PLY header declares {count} {'vertices' if name == 'vertex' else name + ' records'}, "
                f"more than its {body} bytes of data can hold"
            )


def _check_off(data: bytes, max_triangles: int) -> None:
    m = re.match(rb"\s*[A-Z]*OFF\s+(?:#[^\n]*\s+)*(\d{1,18})\s+(\d{1,18})", data[:4096])
    if m is None:
        return
    vertices, faces = int(m.group(1)), int(m.group(2))
    _over(faces, "faces", max_triangles)
    if vertices * 6 > len(data):  # "0 0 0\n" is the shortest vertex line
        raise MeshError(
            f"the OFF header declares {vertices} vertices, more than its {len(data)} bytes can hold"
        )


def _check_stl(data: bytes, max_triangles: int) -> None:
    count = binary_stl_count(data)
    if count is None and data.lstrip()[:5].lower() != b"solid":
        raise MeshError("not a valid STL file: a binary STL must be 84 + 50 x (triangle count) bytes "
                        "long (truncated?), an ASCII STL starts with 'solid'")
    _over(count if count is not None else data.count(b"endloop"), "triangles", max_triangles)


def precheck(data: bytes, ftype: str, max_triangles: int,
             siblings: Mapping[str, bytes] | None = None) -> GltfParts | None:
    """Refuse malformed, over-limit or outward-pointing files from what they claim, before parsing.
    ``siblings``: the files beside the mesh by the names it uses (None: it must be self-contained).
    Returns the checked document of a glTF/GLB (so it is parsed once), else None."""
    try:
        return _precheck(data, ftype, max_triangles, siblings)
    except MeshError:
        raise
    except (TypeError, KeyError, ValueError, AttributeError, IndexError, struct.error) as exc:
        # a document of the wrong shape somewhere the checks did not expect it
        raise MeshError(f"could not read the {ftype.upper()} data: malformed ({type(exc).__name__})") from exc


def _precheck(data: bytes, ftype: str, max_triangles: int,
              siblings: Mapping[str, bytes] | None) -> GltfParts | None:
    if ftype == "stl":
        _check_stl(data, max_triangles)
    elif ftype in ("gltf", "glb"):
        return check_gltf(data, ftype == "glb", max_triangles, siblings)
    elif ftype == "obj":
        _check_obj(data, max_triangles, siblings is None)
    elif ftype == "ply":
        _check_ply(data, max_triangles)
    elif ftype == "off":
        _check_off(data, max_triangles)
    return None  # 3MF and CAD: their readers judge them (threemf_package.py, cad_check.py)
