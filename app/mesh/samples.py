"""The sample files (``meshes/samples/``, made by ``meshes/make_samples.py``): one small legal mesh
per format the readers take, the OBJ with its MTL beside it. A render worker loads each once at
start-up, so every reader's lazy imports and caches are in place before an upload is parsed under
the sandbox guard; read from the package data, never exported through trimesh (whose 3MF writer
needs networkx, which a plain install does not have)."""

from __future__ import annotations

from app.common import resources

SAMPLE_STEM = "tetra"
SIBLINGS = {"obj": ("tetra.mtl",)}  # format -> the files its sample names beside itself


def sample_bytes(file_type: str) -> tuple[bytes, dict[str, bytes] | None]:
    """The sample of ``file_type`` (one of FORMATS) and its siblings by name (None: self-contained).
    OSError if the package data is not installed."""
    data = resources.read_bytes("meshes", f"samples/{SAMPLE_STEM}.{file_type}")
    names = SIBLINGS.get(file_type, ())
    return data, ({n: resources.read_bytes("meshes", f"samples/{n}") for n in names} if names else None)

