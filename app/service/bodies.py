"""The JSON bodies the API answers with, as models for its OpenAPI document (the routes build
the same fields as dicts; tests/service/test_openapi.py checks that a generated client reads
them). Extra fields are allowed: a client must ignore what it does not know."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field


class _Open(BaseModel):
    model_config = ConfigDict(extra="allow")


class BuiltinMesh(_Open):
    """A built-in mesh of ``GET /v1/meshes``."""

    name: str
    description: str
    triangles: int
    vertices: int
    hash: str = Field(description="sha256 of the mesh's content (usable wherever a name is)")


class MeshInfo(_Open):
    """A mesh's counts, parts and materials (``GET /v1/meshes/{mesh}``, ``POST /v1/meshes``)."""

    hash: str = Field(description="sha256 of the mesh file and the extra files it came with")
    name: str
    triangles: int
    vertices: int
    format: str | None = Field(description="the mesh file's format (ply for the built-ins)")
    parts: list[dict[str, Any]] = Field(description="the file's parts with their materials")
    notes: list[str] = Field(description="what the file has that Facet does not draw (e.g. textures)")
    closed: bool | None = Field(None, description="watertight (uploads only)")
    bytes: int | None = Field(None, description="the upload's size (uploads only)")
    description: str | None = Field(None, description="built-ins only")


class MeshList(_Open):
    """``GET /v1/meshes``: the built-ins, this server's uploads and the mesh formats it reads."""

    builtin: list[BuiltinMesh]
    uploaded: list[MeshInfo]
    formats: list[str]


class Health(_Open):
    status: str
    version: str


class Readiness(_Open):
    """``GET /readyz``: ``ready`` alone without the token (when one is set); with it, the pool's
    probe, queue and workers too."""

    ready: bool


RESPONSE_MODELS: list[type[BaseModel]] = [BuiltinMesh, MeshInfo, MeshList, Health, Readiness]
