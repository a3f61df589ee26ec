"""The names a mesh file gives other files (an OBJ's ``mtllib``, a glTF's buffer URIs), and whether
such a name may be read: only a plain relative name inside the mesh's own folder is.

Refused, with the reason said (``problem``): an empty name, a backslash (a Windows separator or an
escape trick), control characters, an absolute path, a home folder (``~``), a scheme (``http:``,
``file:``, ``data:`` is handled before this, a drive ``C:``), a ``..`` segment and empty segments.
Sub-folders (``textures/a.bin``) are inside the folder and allowed; whether a symbolic link leaves
the folder is checked where the file is read (app/mesh/siblings.py). glTF URIs are
percent-decoded first (``%2e%2e/`` is ``../``).
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping
from urllib.parse import unquote

MAX_NAME = 1024  # characters in one reference
MAX_MTLLIBS = 64  # material files named by one OBJ

_SCHEME = re.compile(r"[A-Za-z][A-Za-z0-9+.\-]*:")
# C0 (tab included), DEL, C1 (NEL among them) and the Unicode line/paragraph separators: every
# character that str.splitlines (trimesh's MTL reader) or a terminal treats as more than a letter
CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029]")
_TEXTURE_FILE = re.compile(rb"^comment[ \t]+TextureFile[ \t]+(.+?)[ \t]*\r?$", re.IGNORECASE | re.MULTILINE)
CONTROL_IN_LINE = re.compile("[\x00-\x08\x0a-\x1f\x7f-\x9f\u2028\u2029]")  # a tab separates words


def problem(name: str) -> str | None:
    """Why ``name`` is not a plain relative file name inside the mesh's folder; None if it is one."""
    if not name.strip():
        return "the name is empty"
    if len(name) > MAX_NAME:
        return f"the name is longer than {MAX_NAME} characters"
    if "\\" in name:
        return "the name contains a backslash"
    if CONTROL.search(name):
        return "the name contains control characters"
    if name.startswith("/"):
        return "it is an absolute path"
    if name.startswith("~"):
        return "it names a home folder"
    if _SCHEME.match(name):
        return "it is a URL or names a drive (it starts with a scheme such as 'http:' or 'C:')"
    segments = name.split("/")
    if ".." in segments:
        return "it climbs out of the mesh's folder with '..'"
    if "" in segments:
        return "it has an empty path segment"
    return None


def uri_name(uri: str) -> str:
    """A glTF URI as a file name (percent-decoded)."""
    return unquote(uri)


def uri_problem(uri: str) -> str | None:
    """``problem`` of a glTF URI, judged raw and percent-decoded."""
    return problem(uri) or problem(uri_name(uri))


def lookup(siblings: Mapping[str, bytes], name: str, *, uri: bool = False) -> bytes | None:
    """The bytes given for ``name`` (as the mesh writes it; a URI also percent-decoded), or None."""
    if name in siblings:
        return siblings[name]
    decoded = uri_name(name) if uri else name
    return siblings.get(decoded)


def decode_text(blob: bytes) -> str:
    """An OBJ's or MTL's bytes as text: UTF-8, else Latin-1 (as the loader reads such files)."""
    try:
        return blob.decode("utf-8")
    except UnicodeDecodeError:
        return blob.decode("latin-1")


def is_data_uri(uri: object) -> bool:
    return isinstance(uri, str) and uri.startswith("data:")


def directive_lines(data: bytes, keyword: bytes) -> Iterator[bytes]:
    """The rest of every line of ``data`` that begins (after blanks) with ``keyword`` and a blank,
    its line end (LF, or CR LF) left out. Found with ``bytes.find`` at C speed, each line looked at
    once however long: a 20 MB face line costs one pass, not a regular-expression try per byte."""
    at = data.find(keyword)
    while at >= 0:
        start = data.rfind(b"\n", 0, at) + 1
        end = data.find(b"\n", at)
        end = len(data) if end < 0 else end
        after = at + len(keyword)
        if not data[start:at].strip(b" \t") and data[after:after + 1] in (b" ", b"\t"):
            yield data[after + 1:end].removesuffix(b"\r")
        at = data.find(keyword, end)


def mtllib_names(data: bytes, exists: object = None) -> list[str]:
    """The material files an OBJ names on its ``mtllib`` lines, in order, without repeats.

    A line names several files separated by blanks; where the whole rest of the line is one name
    that ``exists`` (a predicate, e.g. a file beside the mesh), that name is taken instead, so
    ``mtllib my model.mtl`` works where such a file is there. A line with control characters in it
    (``mtllib a.mtl\\rmap_Kd x.png``) is one name, which ``problem`` refuses."""
    names: list[str] = []
    for line in directive_lines(data, b"mtllib"):
        rest = decode_text(line).strip(" \t")
        words = [rest] if CONTROL_IN_LINE.search(rest) else rest.split()
        if len(words) > 1 and callable(exists) and exists(rest):
            words = [rest]
        for word in words:
            if word not in names:
                names.append(word)
    return names[:MAX_MTLLIBS]


def buffer_uris(document: Mapping[str, object]) -> list[tuple[int, str]]:
    """(index, uri) of every glTF buffer that names a file (data: URIs and GLB chunks excluded)."""
    buffers = document.get("buffers", [])
    out = []
    for i, buffer in enumerate(buffers if isinstance(buffers, list) else []):
        uri = buffer.get("uri") if isinstance(buffer, dict) else None
        if isinstance(uri, str) and not is_data_uri(uri):
            out.append((i, uri))
    return out


def ply_texture_names(payload: bytes) -> list[str]:
    """The names of the header's ``comment TextureFile`` lines (latin-1, as the header is read)."""
    header = payload[: max(payload.find(b"end_header"), 0)]
    return [m.group(1).decode("latin-1") for m in _TEXTURE_FILE.finditer(header)]
