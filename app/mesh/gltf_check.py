"""The structure of an untrusted glTF/GLB, checked before any parser runs (app/mesh/precheck.py):
the GLB container read as trimesh reads it, the buffers (self-contained, or files beside the mesh by
plain relative names), views and accessors within their buffers, the node tree (no cycles, no
shared children), instancing and the triangles it places. See precheck.py for the reference rules.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Mapping
from typing import Any, NamedTuple

from app.common.errors import MeshError
from app.mesh import references

MAX_GLTF_JSON_STRUCTURES = 200_000  # JSON objects + arrays in a glTF document (parse time)
MAX_INSTANCES = 10_000  # mesh instances placed by a glTF scene graph
MAX_BUFFERLESS_BYTES = 16 * 1024 * 1024  # zero-filled (bufferless) glTF accessors

_COMPONENT_BYTES = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
_TYPE_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


def _over(count: int, what: str, max_triangles: int) -> None:
    if count > max_triangles:
        raise MeshError(f"the mesh has {count} {what}, more than the limit of {max_triangles} triangles", 413)


class GltfParts(NamedTuple):
    """A checked glTF document and its GLB binary chunk (None for a .gltf or a GLB without one)."""

    document: dict[str, Any]
    binary: bytes | None


def _bin_chunk(data: bytes, offset: int) -> tuple[bytes | None, str]:
    """The first BIN chunk from ``offset`` on, walking chunk by chunk as trimesh's GLB reader does
    (no padding between chunks); else None and why."""
    while offset + 8 <= len(data):
        length, kind = struct.unpack_from("<I4s", data, offset)
        end = offset + 8 + length
        if end > len(data):
            left = len(data) - offset - 8
            return None, f"its chunk at byte {offset} claims {length} bytes, but {left} follow (truncated?)"
        if kind == b"BIN\0":
            return data[offset + 8 : end], ""
        offset = end
    return None, "it has no BIN chunk"


def glb_json(data: bytes) -> bytes:
    """A GLB's JSON chunk, its headers checked."""
    if len(data) < 20:
        raise MeshError("not a valid GLB file: shorter than its 20 bytes of headers")
    _magic, version, _length = struct.unpack_from("<4sII", data)
    json_length, json_type = struct.unpack_from("<I4s", data, 12)
    if version != 2:
        raise MeshError(f"not a readable GLB file: container version {version}; only glTF 2 is read")
    if json_type != b"JSON":
        raise MeshError("not a valid GLB file: its first chunk is not the JSON chunk")
    if 20 + json_length > len(data):
        raise MeshError(f"not a valid GLB file: its JSON chunk claims {json_length} bytes, but only "
                        f"{len(data) - 20} follow the headers")
    return data[20 : 20 + json_length]


def glb_chunks(data: bytes) -> tuple[bytes, bytes | None, str]:
    """A GLB's JSON chunk, its BIN chunk (None if it has none) and, then, why not.

    As trimesh reads it: the BIN chunk starts right after the JSON chunk's declared length (a JSON
    chunk whose length is not a multiple of 4 is followed at once by the next chunk header). A file
    whose declared length leaves out padding that is really there is read at the padded offset."""
    text = glb_json(data)
    json_length = len(text)
    binary, why = _bin_chunk(data, 20 + json_length)
    if binary is None and json_length % 4:
        padded, _ = _bin_chunk(data, 20 + json_length + (-json_length % 4))
        binary = padded if padded is not None else binary
    return text, binary, why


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


def _data_uri_size(i: int, uri: str) -> int:
    index = uri.find("base64,")
    if index < 0:
        raise MeshError(f"glTF buffer {i} has a data URI that is not base64")
    return (len(uri) - index - 7) * 3 // 4  # at most; trimesh decodes it


def _buffer_size(i: int, uri: str, siblings: Mapping[str, bytes] | None) -> int:
    """The bytes a glTF buffer's URI gives: a data URI, or a file beside the mesh."""
    shown = repr(uri[:80])
    if references.is_data_uri(uri):
        return _data_uri_size(i, uri)
    if siblings is None:
        raise MeshError(f"the mesh refers to an external file ({shown}); only self-contained files work")
    reason = references.uri_problem(uri)
    if reason is not None:
        raise MeshError(f"glTF buffer {i} refers to an external file ({shown}) that is not read: {reason}")
    blob = references.lookup(siblings, uri, uri=True)
    if blob is None:
        raise MeshError(f"glTF buffer {i} refers to an external file ({shown}), which was not given "
                        "beside the mesh")
    return len(blob)


def _buffer_sizes(document: dict[str, Any], parts: tuple[bytes | None, str] | None,
                  siblings: Mapping[str, bytes] | None) -> list[int]:
    sizes = []
    for i, buffer in enumerate(_items(document, "buffers")):
        declared = _natural(buffer.get("byteLength", 0), "buffer byteLength")
        uri = buffer.get("uri")
        if uri is None:
            if parts is None or i != 0:
                raise MeshError(f"glTF buffer {i} has no data (no uri and no GLB binary chunk)")
            if parts[0] is None:
                raise MeshError(f"glTF buffer 0 has no data: the GLB's BIN chunk is missing ({parts[1]})")
            actual = len(parts[0])
        elif isinstance(uri, str):
            actual = _buffer_size(i, uri, siblings)
        else:
            raise MeshError(f"glTF buffer {i} has a uri that is not a string")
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


def gltf_document(text: bytes, binary: bool) -> dict[str, Any]:
    """The glTF JSON parsed, within the structure limit."""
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
    return document


def check_gltf(data: bytes, binary: bool, max_triangles: int,
                siblings: Mapping[str, bytes] | None) -> GltfParts:
    text, chunk, why = glb_chunks(data) if binary else (data, None, "")
    document = gltf_document(text, binary)
    buffers = _buffer_sizes(document, (chunk, why) if binary else None, siblings)
    _check_accessors(document, buffers)
    _check_nodes(document, max_triangles)
    return GltfParts(document, chunk)


