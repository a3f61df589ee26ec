"""Exact vertex merging (app/mesh/vector_rows.group_rows, issue 21 item 2): the same groups as
np.unique(axis=0) on any rows, float32 rows merged on their own bit patterns (a binary STL's
corners, without a float64 copy), and exact even when every hash prefix collides."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.mesh import load_mesh, vector_rows
from app.mesh.vector_rows import group_rows
from tests.gpu.test_crease_images import nut_triangles, stl_bytes

value = st.sampled_from([0.0, -0.0, 1.0, -1.0, 0.5, 1e-30, 3.0])


def assert_groups_like_unique(rows: np.ndarray) -> None:
    """Same partition as np.unique(axis=0) (on values: -0.0 == 0.0), groups numbered by first
    occurrence, and rows[first][inverse] == rows."""
    first, inverse = group_rows(rows)
    _, unique_first, unique_inverse = np.unique(np.asarray(rows, np.float64) + 0.0, axis=0,
                                                return_index=True, return_inverse=True)
    assert np.array_equal(first, np.sort(unique_first))
    assert (rows[first][inverse] == rows).all()
    relabel = np.empty(len(first), dtype=np.int64)  # unique's labels -> group_rows' labels
    relabel[unique_inverse.ravel()] = inverse
    assert np.array_equal(relabel[unique_inverse.ravel()], inverse)


@settings(max_examples=150, deadline=None)
@given(rows=st.lists(st.tuples(value, value, value), min_size=1, max_size=40),
       dtype=st.sampled_from([np.float32, np.float64, np.int64]))
def test_groups_equal_nps_unique(rows, dtype):
    assert_groups_like_unique(np.array(rows, dtype=np.float64).astype(dtype))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_exact_when_every_hash_prefix_collides(monkeypatch, dtype):
    """With the hash's multiplier 0 every row hashes alike: all rows fall into one run, which
    is re-sorted by the rows themselves."""
    monkeypatch.setattr(vector_rows, "_MIX", np.uint64(0))
    rows = np.random.default_rng(3).integers(-2, 3, size=(500, 3)).astype(dtype)
    assert_groups_like_unique(rows)


def test_stl_merges_in_float32_exactly_as_in_float64():
    """The loader merges a binary STL's float32 corners; the same corners as float64 give the
    same vertices, faces and vertex order."""
    nut, _ = nut_triangles()
    mesh = load_mesh(stl_bytes(nut), "stl")
    corners = nut.astype(np.float32).reshape(-1, 3)
    first32, inverse32 = group_rows(corners)
    first64, inverse64 = group_rows(corners.astype(np.float64))
    assert np.array_equal(first32, first64) and np.array_equal(inverse32, inverse64)
    assert len(mesh.vertices) == len(first32) and np.array_equal(mesh.faces.ravel(), inverse32)
    assert mesh.vertices.dtype == np.float64
