"""Content hashes that cannot collide by construction (issue 19 item 4): one framing, stated in
docs/formats.md, for the mesh alone, the mesh with siblings, arrays and the ETag."""

from __future__ import annotations

import hashlib
import struct

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from app.mesh import content_digest, mesh_from_arrays
from app.mesh.content_hash import (
    ARCHIVE_TAG,
    ARRAYS_TAG,
    ETAG_TAG,
    MESH_TAG,
    TEXTURE_TAG,
    FramedHash,
    array_fields,
    digest,
    frame,
    mesh_fields,
    mesh_file_digest,
    unframe,
)
from app.service.state import etag

X = b"mtllib a.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl red\nf 1 2 3\n"
MTL = b"newmtl red\nKd 1 0 0\n"


def old_sibling_framing(name: str, blob: bytes) -> bytes:
    """What app/mesh/siblings.py appended after the mesh bytes before the fix (one sibling)."""
    encoded = name.encode()
    return b"\0facet-sibling\0" + struct.pack("<Q", len(encoded)) + encoded + struct.pack("<Q", len(blob)) \
        + blob


def old_content_digest(data: bytes, siblings: dict[str, bytes]) -> str:
    """The hash before the fix: sha256(data), then each sibling's framing."""
    h = hashlib.sha256(data)
    for name in sorted(siblings):
        h.update(old_sibling_framing(name, siblings[name]))
    return h.hexdigest()


def spec_digest(data: bytes, siblings: dict[str, bytes]) -> str:
    """docs/formats.md's formula, written out independently of app/mesh/content_hash.py."""
    fields = [data] + [part for name in sorted(siblings) for part in (name.encode(), siblings[name])]
    framed = b"facet/mesh-v2\0" + b"".join(struct.pack("<Q", len(f)) + f for f in fields)
    return hashlib.sha256(framed).hexdigest()


def test_the_old_collision_is_gone() -> None:
    """Y = X ‖ framing(a.mtl) hashed like X with a.mtl under the old scheme; now they differ, and
    the same trick on the new framing (appending its tail to the file) differs too."""
    forged = X + old_sibling_framing("a.mtl", MTL)
    assert old_content_digest(forged, {}) == old_content_digest(X, {"a.mtl": MTL})  # the attack, as it was
    assert content_digest(forged) != content_digest(X, {"a.mtl": MTL})
    new_tail = frame(MESH_TAG, mesh_fields(X, {"a.mtl": MTL}))[len(MESH_TAG) + 1 + 8 + len(X):]
    assert content_digest(X + new_tail) != content_digest(X, {"a.mtl": MTL})


@pytest.mark.parametrize("siblings", [{}, {"a.mtl": MTL}, {"b.bin": b"\0" * 9, "a.mtl": b""}])
def test_content_digest_is_the_documented_formula(siblings: dict[str, bytes]) -> None:
    assert content_digest(X, siblings) == spec_digest(X, siblings)
    assert content_digest(X, siblings or None) == spec_digest(X, siblings)
    assert content_digest(X) != hashlib.sha256(X).hexdigest()  # a file alone is framed too


def test_a_file_hashed_in_blocks_matches_and_a_short_read_is_an_error() -> None:
    blocks = [X[:7], X[7:20], X[20:]]
    assert mesh_file_digest(len(X), iter(blocks)) == content_digest(X)
    with pytest.raises(ValueError, match="expected"):
        mesh_file_digest(len(X) + 1, iter(blocks))
    with pytest.raises(ValueError, match="expected"):
        mesh_file_digest(len(X) - 1, iter(blocks))


def test_tags_are_distinct_and_nul_free() -> None:
    tags = [MESH_TAG, ARRAYS_TAG, ETAG_TAG, TEXTURE_TAG, ARCHIVE_TAG]
    assert len(set(tags)) == len(tags) and all(b"\0" not in t for t in tags)
    assert len({digest(t, [X]) for t in tags}) == len(tags)  # domain separation
    with pytest.raises(ValueError):
        FramedHash(b"bad\0tag")


names = st.text(st.characters(blacklist_categories=("Cs",)), max_size=12)
sibling_maps = st.dictionaries(names, st.binary(max_size=40), max_size=4)


def decode_mesh(framed: bytes) -> tuple[bytes, dict[str, bytes]]:
    """(data, siblings) back from a mesh frame: the framing loses nothing."""
    tag, fields = unframe(framed)
    assert tag == MESH_TAG and len(fields) % 2 == 1
    data, rest = fields[0], fields[1:]
    return data, {rest[i].decode(): rest[i + 1] for i in range(0, len(rest), 2)}


@given(st.binary(max_size=80), sibling_maps)
def test_the_mesh_framing_decodes_back_to_its_input(data: bytes, siblings: dict[str, bytes]) -> None:
    """Injective: the framed bytes give back exactly (data, siblings), so two different inputs
    never share framed bytes (and so share a hash only through a sha256 collision)."""
    framed = frame(MESH_TAG, mesh_fields(data, siblings))
    assert decode_mesh(framed) == (data, siblings)
    assert hashlib.sha256(framed).hexdigest() == content_digest(data, siblings)


@given(st.binary(max_size=40), sibling_maps, st.binary(max_size=40), sibling_maps)
def test_distinct_inputs_give_distinct_frames(a: bytes, sa: dict, b: bytes, sb: dict) -> None:
    if (a, sa) != (b, sb):
        assert frame(MESH_TAG, mesh_fields(a, sa)) != frame(MESH_TAG, mesh_fields(b, sb))


@given(st.lists(st.binary(max_size=30), max_size=6))
def test_unframe_inverts_frame(fields: list[bytes]) -> None:
    assert unframe(frame(ETAG_TAG, fields)) == (ETAG_TAG, fields)


NOT_FRAMES = [b"no-nul", MESH_TAG + b"\0" + b"\1\0", MESH_TAG + b"\0" + struct.pack("<Q", 5) + b"abc"]


@pytest.mark.parametrize("blob", NOT_FRAMES)
def test_unframe_refuses_what_is_not_a_frame(blob: bytes) -> None:
    with pytest.raises(ValueError):
        unframe(blob)


def test_array_hashes_keep_their_slots_apart() -> None:
    """Normals, materials and shapes are separate fields: moving bytes between slots, or the same
    bytes in another shape, changes the hash."""
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    f = np.array([[0, 1, 2], [1, 3, 2]])
    plain = mesh_from_arrays(v, f)
    assert plain.content_hash == mesh_from_arrays(v.tolist(), f.tolist()).content_hash
    with_normals = mesh_from_arrays(v, f, normals=np.tile([0.0, 0.0, 1.0], (4, 1)))
    assert len({plain.content_hash, with_normals.content_hash}) == 2
    assert array_fields([v, None], None) != array_fields([v.reshape(6, 2), None], None)
    swapped = digest(ARRAYS_TAG, array_fields([None, v], None))
    assert digest(ARRAYS_TAG, array_fields([v, None], None)) != swapped
    assert digest(ARRAYS_TAG, array_fields([v], None)) != digest(ARRAYS_TAG, array_fields([v], "()"))


def test_etag_parts_are_framed() -> None:
    """Joining with a newline made ("a\\nb", "c") and ("a", "b\\nc") one ETag; framed they differ."""
    assert etag("a\nb", "c") != etag("a", "b\nc")
    assert etag("mesh", "scene") == etag("mesh", "scene") and etag("mesh", "scene").startswith('"')
