"""What a STEP, IGES or BREP file must look like before OpenCascade sees it (app/mesh/cad.py calls
``check_cad`` in the parent, without OpenCascade): text without binary bytes, the format's opening
and closing records present (a truncated file is refused, not half read), and for STEP the
assembly tree (``NEXT_ASSEMBLY_USAGE_OCCURRENCE`` links between product definitions) acyclic and
placing at most ``MAX_INSTANCES`` instances, counted before anything is expanded: a nested
assembly that references one part ten times per level for ten levels (the STEP form of the
billion-laughs bomb) is a 413 here, not an hour of OpenCascade.

Each check is linear in the file's size (regular expressions without backtracking across lines).
"""

from __future__ import annotations

import re
from collections import defaultdict

from app.common.errors import MeshError

MAX_INSTANCES = 100_000  # placed part instances of a STEP assembly (each is tessellated or copied)
SNIFF_BYTES = 4096

_BINARY = re.compile(rb"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")
_STEP_MAGIC = re.compile(rb"\A(?:\xef\xbb\xbf)?\s*ISO-10303-21\s*;")
_STEP_END = re.compile(rb"END-ISO-10303-21\s*;\s*\Z")
_NAUO = re.compile(rb"NEXT_ASSEMBLY_USAGE_OCCURRENCE\s*\((?:\s*'(?:[^']|'')*'\s*,){3}\s*#(\d+)\s*,\s*#(\d+)")
_IGES_LINE = re.compile(rb"\A.{72}S[ 0-9]{7}\r?\n")
_IGES_END = re.compile(rb".{72}T[ 0-9]{7}\s*\Z")
_BREP_MAGIC = b"CASCADE Topology V"


def sniff_cad(head: bytes) -> str | None:
    """"step", "iges" or "brep" if the file's first bytes say so, else None."""
    if _STEP_MAGIC.match(head):
        return "step"
    if _IGES_LINE.match(head):
        return "iges"
    if _BREP_MAGIC in head[:256]:
        return "brep"
    return None


def check_cad(data: bytes, kind: str) -> None:
    """Refuse a file that is binary, truncated, of another format or an assembly bomb (MeshError)."""
    what = kind.upper()
    if _BINARY.search(data):
        raise MeshError(f"not a {what} file: it holds binary data ({what} files are text)")
    if kind == "step":
        _check_step(data)
    elif kind == "iges":
        if not _IGES_LINE.match(data):
            raise MeshError("not an IGES file: its first line is not an 80-column Start record")
        if not _IGES_END.search(data[-SNIFF_BYTES:]):
            raise MeshError("the IGES file is truncated: it does not end with its Terminate record")
    elif _BREP_MAGIC not in data[:256]:
        raise MeshError("not a BREP file: it does not begin with 'CASCADE Topology V...'")


def _check_step(data: bytes) -> None:
    if not _STEP_MAGIC.match(data):
        raise MeshError("not a STEP file: it does not begin with 'ISO-10303-21;'")
    if not _STEP_END.search(data[-SNIFF_BYTES:]):
        raise MeshError("the STEP file is truncated: it does not end with 'END-ISO-10303-21;'")
    children: dict[bytes, list[bytes]] = defaultdict(list)
    for parent, child in _NAUO.findall(data):
        children[parent].append(child)
    if children:
        _count_instances(children)


def _count_instances(children: dict[bytes, list[bytes]]) -> None:
    """Instances the assembly tree places (memoised depth-first: linear in the links), refusing a
    cycle (an assembly that contains itself) and more than ``MAX_INSTANCES``."""
    placed: dict[bytes, int] = {}
    on_path: set[bytes] = set()
    for root in list(children):
        stack: list[tuple[bytes, int]] = [(root, 0)]
        while stack:
            node, next_child = stack.pop()
            if node in placed:
                continue
            kids = children.get(node, [])
            if next_child == 0:
                on_path.add(node)
            if next_child < len(kids):
                stack.append((node, next_child + 1))
                child = kids[next_child]
                if child in on_path:
                    raise MeshError("the STEP assembly contains itself (a cycle of assembly links)")
                if child not in placed:
                    stack.append((child, 0))
                continue
            on_path.discard(node)
            placed[node] = 1 + sum(placed[kid] for kid in kids)
            if placed[node] > MAX_INSTANCES:
                raise MeshError(f"the STEP assembly places more than {MAX_INSTANCES} part instances, "
                                "over the limit", 413)
