"""The untrusted half of reading a 3MF file (app/mesh/threemf.py): the OPC package (a ZIP), its XML
and the values in it.

ZIP: judged from its central directory before anything is inflated, never extracted to disk (the
entry names are never used as paths). Refused: not a ZIP or a damaged one, more than
``MAX_ENTRIES`` entries, encrypted entries, compression other than stored/deflate (OPC allows only
those), two parts whose names differ only in case, declared sizes over ``MAX_TOTAL_BYTES`` in all or
over ``model_cap(max_triangles)`` for the model part, and an entry over ``RATIO_FLOOR`` bytes that
claims to inflate more than ``MAX_RATIO`` times (a zip bomb). A header that lies about the size
changes nothing: a part is read in chunks with a cap (zipfile also stops at the declared size and
then fails the CRC check), so at most the cap is ever inflated, and never all at once. Only the
model part and _rels/.rels are ever inflated, so entries sharing compressed data (overlapping-entry
bombs) multiply nothing.

XML: defusedxml's ``DefusedXMLParser(forbid_dtd=True)`` supplies the expat parser with its refusing
handlers: a ``<!DOCTYPE`` stops the parse where it starts, before any entity can be declared (billion
laughs, quadratic blow-up), and entity declarations and external references (XXE) are refused too.
Only the element handlers are replaced by the caller's, called straight from expat: the pure-Python
ElementTree layer between them cost about 1.2 s more per million triangles (see threemf.py).

Values: ids and indices are decimal integers below 2^31, coordinates finite numbers (a batch is
converted by numpy at once; only a failing batch is searched for the string to name), transforms
twelve finite numbers, colours #RRGGBB[AA] (converted from sRGB to linear).
"""

from __future__ import annotations

import re
import struct
import zipfile
import zlib
from collections.abc import Callable, Iterator
from io import BytesIO
from typing import Any
from urllib.parse import unquote
from xml.parsers import expat

import numpy as np
from defusedxml import DefusedXmlException, DTDForbidden
from defusedxml.ElementTree import DefusedXMLParser

from app.common.errors import MeshError

MAX_ENTRIES = 4096  # parts in a package (a 3MF has a handful: model, rels, thumbnails, textures)
MAX_TOTAL_BYTES = 1 << 30  # declared uncompressed bytes of all entries together
MODEL_SLACK_BYTES = 16 << 20  # model part: this much XML for resources, metadata and the like ...
MODEL_BYTES_PER_TRIANGLE = 512  # ... plus this much per allowed triangle (its share of vertices included)
MAX_RATIO = 200  # inflated / compressed size; XML meshes deflate 4-10x, a run of zeros about 1000x
RATIO_FLOOR = 1 << 20  # entries smaller than this may have any ratio
MAX_RELS_BYTES = 1 << 20
CHUNK_BYTES = 1 << 20

COLOR = re.compile(r"#([0-9a-fA-F]{6})([0-9a-fA-F]{2})?")
MODEL_RELATIONSHIP = "http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"
RELS_NS = "http://schemas.openxmlformats.org/package/2006/relationships"
DEFAULT_MODEL_PART = "3d/3dmodel.model"


def model_cap(max_triangles: int) -> int:
    """The most XML bytes a model part may hold for a given triangle limit."""
    return min(MAX_TOTAL_BYTES, MODEL_SLACK_BYTES + MODEL_BYTES_PER_TRIANGLE * max(0, max_triangles))


def part_name(name: str) -> str:
    """An OPC part name as a lookup key: percent-decoded, no leading slash, case-folded."""
    return unquote(name).strip().lstrip("/").lower()


def referenced_part(path: str) -> str:
    """The part key of a component's ``p:path`` (production extension): an absolute part name
    inside the package ("/3D/Objects/object_1.model"); anything that could leave it is refused."""
    raw = unquote(path).strip()
    segments = raw.split("/")[1:]
    if (not raw.startswith("/") or "\\" in raw or ":" in raw or "\0" in raw
            or any(s in ("", ".", "..") for s in segments)):
        raise MeshError(f"the 3MF names a model part outside the package ({path[:80]!r}); a p:path is an "
                        "absolute part name such as /3D/Objects/object_1.model")
    return part_name(raw)


def find_part(package: zipfile.ZipFile, key: str) -> zipfile.ZipInfo:
    """The package entry of part ``key`` (``part_name``), or a MeshError naming it."""
    for info in package.infolist():
        if part_name(info.filename) == key and not info.is_dir():
            return info
    raise MeshError(f"the 3MF names a part the package does not hold ({key[:80]!r}; a production "
                    "extension p:path, or a slicer's settings)")


def open_package(data: bytes, max_triangles: int) -> tuple[zipfile.ZipFile, zipfile.ZipInfo]:
    """The package and its root model part, after checking everything its directory claims."""
    if not data.startswith(b"PK"):
        raise MeshError("not a 3MF file: a 3MF is a ZIP package, and this does not start like one")
    try:
        package = zipfile.ZipFile(BytesIO(data))
        entries = package.infolist()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, OSError, EOFError, struct.error,
            NotImplementedError) as exc:
        raise MeshError(f"not a valid 3MF file: the ZIP package is truncated or damaged ({exc})") from exc
    if len(entries) > MAX_ENTRIES:
        raise MeshError(f"the 3MF package has {len(entries)} entries, more than the limit of {MAX_ENTRIES}",
                        413)
    parts: dict[str, zipfile.ZipInfo] = {}
    for info in entries:
        key = part_name(info.filename)
        if info.flag_bits & 0x1:
            raise MeshError(f"the 3MF package entry {info.filename[:80]!r} is encrypted")
        if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
            raise MeshError(f"the 3MF package entry {info.filename[:80]!r} uses ZIP compression method "
                            f"{info.compress_type}; a 3MF uses only stored or deflate")
        if info.file_size > RATIO_FLOOR and info.file_size > MAX_RATIO * max(1, info.compress_size):
            raise MeshError(f"the 3MF package entry {info.filename[:80]!r} claims to inflate "
                            f"{info.file_size // max(1, info.compress_size)} times (a zip bomb?); the limit "
                            f"is {MAX_RATIO}", 413)
        if key in parts and not info.is_dir():
            raise MeshError(f"the 3MF package has two parts named {info.filename[:80]!r}")
        parts[key] = info
    total = sum(info.file_size for info in entries)
    if total > MAX_TOTAL_BYTES:
        raise MeshError(f"the 3MF package claims {total} uncompressed bytes, more than the limit of "
                        f"{MAX_TOTAL_BYTES}", 413)
    model = _root_model(package, parts)
    cap = model_cap(max_triangles)
    if model.file_size > cap:
        raise MeshError(f"the 3MF model part claims {model.file_size} bytes of XML, more than {cap} "
                        f"for {max_triangles} triangles", 413)
    return package, model


def _root_model(package: zipfile.ZipFile, parts: dict[str, zipfile.ZipInfo]) -> zipfile.ZipInfo:
    """The StartPart named by _rels/.rels (its 3dmodel relationship), else 3D/3dmodel.model."""
    target = DEFAULT_MODEL_PART
    rels = parts.get("_rels/.rels")
    if rels is not None:
        targets: list[str] = []

        def start(tag: str, attrib: dict[str, str]) -> None:
            if tag == RELS_NS + "}Relationship" and attrib.get("Type", "").strip() == MODEL_RELATIONSHIP:
                targets.append(attrib.get("Target", ""))

        parse_xml(read_part(package, rels, MAX_RELS_BYTES), "_rels/.rels",
                  lambda parser: setattr(parser, "StartElementHandler", start))
        if targets:
            target = part_name(targets[0])
    if target not in parts:
        where = "its _rels/.rels names" if target != DEFAULT_MODEL_PART else "it has no"
        raise MeshError(f"not a valid 3MF file: {where} model part {target!r}, which is not in the package")
    return parts[target]


def read_part(package: zipfile.ZipFile, info: zipfile.ZipInfo, cap: int) -> Iterator[bytes]:
    """The part's bytes in chunks, refusing (413) past ``cap`` whatever its header said."""
    read = 0
    try:
        with package.open(info) as stream:
            while chunk := stream.read(min(CHUNK_BYTES, cap + 1 - read)):
                read += len(chunk)
                if read > cap:
                    raise MeshError(f"the 3MF part {info.filename[:80]!r} inflates past {cap} bytes, "
                                    "the limit", 413)
                yield chunk
    except MeshError:
        raise
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError, NotImplementedError,
            struct.error) as exc:
        reason = str(exc)[:100] or type(exc).__name__
        raise MeshError(f"the 3MF part {info.filename[:80]!r} is damaged ({reason})") from exc


def parse_xml(chunks: Iterator[bytes], what: str, bind: Callable[[Any], None]) -> None:
    """Feed ``chunks`` to a defused expat parser, on which ``bind(parser)`` sets the element handlers
    (tags arrive as ``namespace}local``, attributes as a dict); a DTD, an entity or malformed XML is
    a MeshError, and so is whatever the handlers raise."""
    parser: Any = DefusedXMLParser(forbid_dtd=True).parser  # expat, with defusedxml's refusals set
    parser.ordered_attributes = False
    for handler in ("StartElementHandler", "EndElementHandler", "StartNamespaceDeclHandler",
                    "EndNamespaceDeclHandler", "CharacterDataHandler", "DefaultHandlerExpand",
                    "CommentHandler", "ProcessingInstructionHandler"):
        setattr(parser, handler, None)  # ElementTree's; no text is needed (no callbacks for it)
    bind(parser)
    try:
        for chunk in chunks:
            parser.Parse(chunk, False)
        parser.Parse(b"", True)
    except DTDForbidden as exc:
        raise MeshError(f"the 3MF {what} has a DTD (<!DOCTYPE {exc.name}>); DTDs and entities are "
                        "refused (entity expansion, external entities)") from exc
    except DefusedXmlException as exc:
        raise MeshError(f"the 3MF {what} declares or references an entity; refused ({exc})") from exc
    except expat.ExpatError as exc:
        raise MeshError(f"the 3MF {what} is not well-formed XML: {exc}") from exc
    except MeshError:
        raise
    except (LookupError, ValueError) as exc:  # the XML declaration names an encoding expat lacks
        raise MeshError(f"the 3MF {what} has an unsupported encoding ({str(exc)[:80]})") from exc


# ------------------------------------------------------------------------------ values


def integer(text: str, what: str, low: int = 0) -> int:
    """A 3MF ST_ResourceID (low=1) or ST_ResourceIndex: a decimal integer below 2^31."""
    value = text.strip()
    if not (value.isascii() and value.isdigit() and len(value) <= 10) or not low <= int(value) < 2**31:
        raise MeshError(f"a 3MF {what} must be an integer from {low} to 2^31-1, not {text[:30]!r}")
    return int(value)


def numbers(strings: list[str], dtype: type, what: str) -> np.ndarray:
    """Attribute strings as one array (float: finite; int: integers), naming the first bad one."""
    values: np.ndarray | None
    try:
        values = np.array(strings, dtype=dtype)
    except (ValueError, OverflowError):
        values = None
    if values is None or (dtype is float and not np.isfinite(values).all()):
        for text in strings:
            try:
                if np.isfinite(np.array(text, dtype=dtype)):
                    continue
            except (ValueError, OverflowError):
                pass
            kind = "a finite number" if dtype is float else "an integer"
            raise MeshError(f"a 3MF {what} is not {kind}: {text[:30]!r}")
    assert values is not None
    return values


def transform(text: str | None) -> np.ndarray:
    """A 3MF ST_Matrix3D as a 4x4 matrix acting on column vectors (identity when absent)."""
    matrix = np.eye(4)
    if text is not None:
        try:
            values = np.array(text.split(), dtype=float)
        except ValueError:
            values = np.empty(0)
        if values.size != 12 or not np.isfinite(values).all():
            raise MeshError(f"a 3MF transform must be 12 finite numbers, not {text[:60]!r}")
        m = values.reshape(4, 3)  # rows m0*, m1*, m2*, m3*: points are row vectors, p' = [p 1] M
        matrix[:3, :3], matrix[:3, 3] = m[:3].T, m[3]
    return matrix


def srgb_color(text: str) -> tuple[tuple[float, float, float], bool]:
    """An sRGB "#RRGGBB[AA]" as linear RGB, and whether it had an alpha below FF."""
    match = COLOR.fullmatch(text.strip())
    if match is None:
        raise MeshError(f"a 3MF colour must be #RRGGBB or #RRGGBBAA, not {text[:30]!r}")
    c = np.array([int(match.group(1)[i : i + 2], 16) for i in (0, 2, 4)]) / 255.0
    rgb = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return (float(rgb[0]), float(rgb[1]), float(rgb[2])), (match.group(2) or "ff").lower() != "ff"
