"""What an untrusted mesh file may claim, checked before any parser runs (app/meshes.py calls
``precheck``): header counts against the file's size and the triangle limit, OBJ face lines and
material paths, and the whole structure of a glTF/GLB document (buffers, views, accessors, the node
tree, instancing). A parser never gets the chance to allocate what a header merely claims, follow a
reference out of the upload, or walk a cyclic or exponential node graph.

Every refusal is a ``MeshError`` (app/common/errors.py): one clear line, and an HTTP status.
"""

from __future__ import annotations

import json
import re
import struct
from typing import Any

from app.common.errors import MeshError

MAX_GLTF_JSON_STRUCTURES = 200_000  # JSON objects + arrays in a glTF document (parse time)
MAX_INSTANCES = 10_000  # mesh instances placed by a glTF scene graph
MAX_BUFFERLESS_BYTES = 16 * 1024 * 1024  # zero-filled (bufferless) glTF accessors
MAX_OBJ_FACE_LINE = 65_536  # bytes in one OBJ face line (~8,000 vertices)

_COMPONENT_BYTES = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
_TYPE_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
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
_OBJ_LONG_FACE = re.compile(rb"(?m)^[ \t]*f[ \t][^\n]{%d}" % MAX_OBJ_FACE_LINE)
_OBJ_MTLLIB = re.compile(rb"(?m)^[ \t]*mtllib[ \t]+([^\r\n]*)")


def _check_obj(data: bytes, max_triangles: int) -> None:
    if _OBJ_LONG_FACE.search(data):  # first: the other patterns would crawl along such a line
        raise MeshError(f"an OBJ face line is longer than {MAX_OBJ_FACE_LINE} bytes, over the limit", 413)
    if _OBJ_ZERO_INDEX.search(data):
        raise MeshError("a face refers to vertex index 0; OBJ indices start at 1")
    _over(data.count(b"\nf ") + data.count(b"\nf\t"), "faces", max_triangles)
    for match in _OBJ_MTLLIB.finditer(data):
        for name in match.group(1).decode("latin-1").split():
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


# ------------------------------------------------------------------------------------ glTF / GLB


def _glb_parts(data: bytes) -> tuple[bytes, int]:
    """The JSON chunk and the BIN chunk's length of a GLB container."""
    if len(data) < 20:
        raise MeshError("not a valid GLB file: shorter than its headers")
    _magic, _version, length = struct.unpack_from("<4sII", data)
    json_length, json_type = struct.unpack_from("<I4s", data, 12)
    if json_type != b"JSON" or 20 + json_length > len(data) or length > len(data):
        raise MeshError("not a valid GLB file: its chunk lengths do not match the file")
    offset = 20 + json_length + (-json_length % 4)
    bin_length = 0
    if offset + 8 <= len(data):
        chunk_length, chunk_type = struct.unpack_from("<I4s", data, offset)
        if chunk_type == b"BIN\0":
            bin_length = min(chunk_length, len(data) - offset - 8)
    return data[20 : 20 + json_length], bin_length


def _items(document: dict[str, Any], key: str) -> list[dict[str, Any]]:
    value = document.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise MeshError(f"the glTF '{key}' must be a list of objects")
    return value


def _index(value: Any, size: int, what: str) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value < size:
        raise MeshError(f"the glTF refers to {what} {str(value)[:20]}, which does not exist")
    return value


def _natural(value: Any, what: str) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < 0:
        raise MeshError(f"the glTF {what} must be a non-negative integer")
    return value


def _buffer_sizes(document: dict[str, Any], bin_length: int | None) -> list[int]:
    sizes = []
    for i, buffer in enumerate(_items(document, "buffers")):
        declared = _natural(buffer.get("byteLength", 0), "buffer byteLength")
        uri = buffer.get("uri")
        if uri is None:
            if bin_length is None or i != 0:
                raise MeshError(f"glTF buffer {i} has no data (no uri and no GLB binary chunk)")
            actual = bin_length
        elif isinstance(uri, str) and uri.startswith("data:") and "base64," in uri:
            actual = (len(uri) - uri.index("base64,") - 7) * 3 // 4
        else:
            shown = repr(str(uri)[:80])
            raise MeshError(f"the mesh refers to an external file ({shown}); only self-contained files work")
        sizes.append(min(declared, actual))
    return sizes


def _check_accessors(document: dict[str, Any], buffers: list[int]) -> None:
    views = _items(document, "bufferViews")
    for i, view in enumerate(views):
        size = buffers[_index(view.get("buffer"), len(buffers), "buffer")]
        start = _natural(view.get("byteOffset", 0), "byteOffset")
        if start + _natural(view.get("byteLength"), "byteLength") > size:
            raise MeshError(f"glTF buffer view {i} lies outside its buffer ({size} bytes)")
        stride = view.get("byteStride")
        if stride is not None and (_natural(stride, "byteStride") < 1 or stride > 252):
            raise MeshError(f"glTF buffer view {i} has a byteStride of {stride}")
    for i, accessor in enumerate(_items(document, "accessors")):
        component, kind = accessor.get("componentType"), accessor.get("type")
        item = (_COMPONENT_BYTES.get(component, 0) if isinstance(component, int) else 0) * (
            _TYPE_COMPONENTS.get(kind, 0) if isinstance(kind, str) else 0)
        if item == 0:
            raise MeshError(f"glTF accessor {i} has an unknown componentType or type")
        count = _natural(accessor.get("count"), "accessor count")
        if "bufferView" not in accessor:
            if count * item > MAX_BUFFERLESS_BYTES:
                raise MeshError(f"glTF accessor {i} is a zero-filled block of {count} items, over the limit",
                                413)
            continue
        view = views[_index(accessor["bufferView"], len(views), "buffer view")]
        stride = view.get("byteStride") or item
        needed = _natural(accessor.get("byteOffset", 0), "byteOffset") + (
            (count - 1) * stride + item if count else 0)
        if needed > view["byteLength"]:
            raise MeshError(f"glTF accessor {i} claims {count} items ({needed} bytes); its buffer view holds "
                            f"{view['byteLength']}")


def _check_nodes(document: dict[str, Any], max_triangles: int) -> None:
    nodes, meshes = _items(document, "nodes"), _items(document, "meshes")
    accessors = _items(document, "accessors")
    parent: dict[int, int] = {}
    for i, node in enumerate(nodes):
        children = node.get("children", [])
        if not isinstance(children, list):
            raise MeshError(f"glTF node {i}: children must be a list")
        for child in children:
            if _index(child, len(nodes), "node") in parent or child == i:
                raise MeshError(f"glTF node {child} has more than one parent; nodes must form a tree")
            parent[child] = i
        if "mesh" in node:
            _index(node["mesh"], len(meshes), "mesh")
    for start in range(len(nodes)):  # with one parent each, a cycle is a walk up that never ends
        at, steps = start, 0
        while at in parent:
            at, steps = parent[at], steps + 1
            if steps > len(nodes):
                raise MeshError("the glTF nodes form a cycle")
    triangles = []
    for mesh in meshes:
        total = 0
        for primitive in mesh.get("primitives", []) if isinstance(mesh.get("primitives"), list) else []:
            attributes = primitive.get("attributes") if isinstance(primitive, dict) else None
            if not isinstance(attributes, dict) or "POSITION" not in attributes:
                continue
            source = primitive.get("indices", attributes["POSITION"])
            total += accessors[_index(source, len(accessors), "accessor")]["count"] // 3
        triangles.append(total)
    placed = [int(n["mesh"]) for n in nodes if "mesh" in n]
    if len(placed) > MAX_INSTANCES:
        raise MeshError(
            f"the glTF scene places {len(placed)} mesh instances, over the limit of {MAX_INSTANCES}", 413
        )
    _over(sum(triangles[m] for m in placed), "triangles (instances included)", max_triangles)


def _check_gltf(data: bytes, binary: bool, max_triangles: int) -> None:
    text, bin_length = _glb_parts(data) if binary else (data, None)
    structures = text.count(b"{") + text.count(b"[")
    if structures > MAX_GLTF_JSON_STRUCTURES:
        raise MeshError(f"the glTF JSON has {structures} objects and arrays, over the limit of "
                        f"{MAX_GLTF_JSON_STRUCTURES}", 413)
    try:
        document = json.loads(text)
    except (ValueError, RecursionError) as exc:
        kind = "GLB" if binary else "GLTF"
        raise MeshError(f"could not read the {kind} data: it is not valid JSON") from exc
    if not isinstance(document, dict):
        raise MeshError("the glTF JSON must be an object")
    buffers = _buffer_sizes(document, bin_length)
    _check_accessors(document, buffers)
    _check_nodes(document, max_triangles)


def precheck(data: bytes, ftype: str, max_triangles: int) -> None:
    """Refuse malformed, over-limit or outward-pointing files from what they claim, before parsing."""
    try:
        _precheck(data, ftype, max_triangles)
    except MeshError:
        raise
    except (TypeError, KeyError, ValueError, AttributeError, IndexError, struct.error) as exc:
        # a document of the wrong shape somewhere the checks did not expect it
        raise MeshError(f"could not read the {ftype.upper()} data: malformed ({type(exc).__name__})") from exc


def _precheck(data: bytes, ftype: str, max_triangles: int) -> None:
    if ftype == "stl":
        _check_stl(data, max_triangles)
    elif ftype in ("gltf", "glb"):
        _check_gltf(data, ftype == "glb", max_triangles)
    elif ftype == "obj":
        _check_obj(data, max_triangles)
    elif ftype == "ply":
        _check_ply(data, max_triangles)
    elif ftype == "off":
        _check_off(data, max_triangles)
