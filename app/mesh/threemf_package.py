"""The untrusted half of reading a 3MF file (app/mesh/threemf.py): the OPC package (a ZIP), its XML
and the values in it.

ZIP: read by Facet's one safe ZIP reader (app/mesh/archive.py: entry count, names, symbolic links,
nested archives, encryption, compression method, declared and inflated sizes, the ratio), never
extracted to disk. On top of it, the model part must fit ``model_cap(max_triangles)`` (declared and
inflated), and _rels/.rels ``MAX_RELS_BYTES``. Only the model part and _rels/.rels are ever
inflated.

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
import zipfile
from collections.abc import Callable, Iterator
from typing import Any
from urllib.parse import unquote
from xml.parsers import expat

import numpy as np
from defusedxml import DefusedXmlException, DTDForbidden
from defusedxml.ElementTree import DefusedXMLParser

from app.common.errors import MeshError
from app.mesh.archive import SafeZip
from app.settings import ARCHIVE_MAX_TOTAL_BYTES

MODEL_SLACK_BYTES = 16 << 20  # model part: this much XML for resources, metadata and the like ...
MODEL_BYTES_PER_TRIANGLE = 512  # ... plus this much per allowed triangle (its share of vertices included)
MAX_RELS_BYTES = 1 << 20

COLOR = re.compile(r"#([0-9a-fA-F]{6})([0-9a-fA-F]{2})?")
MODEL_RELATIONSHIP = "http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"
RELS_NS = "http://schemas.openxmlformats.org/package/2006/relationships"
DEFAULT_MODEL_PART = "3d/3dmodel.model"


def model_cap(max_triangles: int) -> int:
    """The most XML bytes a model part may hold for a given triangle limit."""
    return min(ARCHIVE_MAX_TOTAL_BYTES, MODEL_SLACK_BYTES + MODEL_BYTES_PER_TRIANGLE * max(0, max_triangles))


def part_name(name: str) -> str:
    """An OPC part name as a lookup key: percent-decoded, no leading slash, case-folded."""
    return unquote(name).strip().lstrip("/").lower()


def open_package(data: bytes, max_triangles: int) -> tuple[SafeZip, zipfile.ZipInfo]:
    """The package and its root model part, after checking everything its directory claims."""
    package = SafeZip(data, "the 3MF package")
    model = _root_model(package)
    cap = model_cap(max_triangles)
    if model.file_size > cap:
        raise MeshError(f"the 3MF model part claims {model.file_size} bytes of XML, more than {cap} "
                        f"for {max_triangles} triangles", 413)
    return package, model


def _root_model(package: SafeZip) -> zipfile.ZipInfo:
    """The StartPart named by _rels/.rels (its 3dmodel relationship), else 3D/3dmodel.model."""
    target = DEFAULT_MODEL_PART
    parts = {part_name(info.filename): info for info in package.files()}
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


def read_part(package: SafeZip, info: zipfile.ZipInfo, cap: int) -> Iterator[bytes]:
    """The part's bytes in chunks, refusing (413) past ``cap`` whatever its header said."""
    return package.read(info, cap)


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
