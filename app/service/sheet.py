"""Contact sheets (``POST /v1/render/sheet``): the request, its expansion into one scene per tile
(a base scene plus ``vary`` one field over several values, or a list of partial ``variations``),
and the grid. The worker renders the tiles and composes the image (app/worker.py)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from app.common.errors import FacetError
from app.scene import DOTTED_PATH, Scene, deep_merge, nested
from app.service.errors import validation_error
from app.settings import MAX_SHEET_TILES


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


# a scene as a JSON object (merged, then validated as a Scene per tile): as many keys as Scene has fields
PartialScene = Annotated[dict[str, Any], Field(max_length=len(Scene.model_fields))]


class SheetVary(_Strict):
    field: str = Field(pattern=f"^{DOTTED_PATH}$", description="dotted scene path, e.g. material.m")
    values: list[Any] = Field(
        min_length=1, max_length=MAX_SHEET_TILES, description="one tile per value (FACET_MAX_SHEET_TILES)"
    )


class SheetRequest(_Strict):
    """POST /v1/render/sheet: one mesh, several scenes (a base scene plus per-tile changes)."""

    mesh: str | None = Field(None, description="built-in name or uploaded hash (multipart: the file part)")
    scene: PartialScene = Field(default_factory=dict, description="the base scene")
    vary: SheetVary | None = Field(
        None, description="one field, several values (e.g. material.m: [1, 3, 11])"
    )
    variations: list[PartialScene] | None = Field(
        None,
        min_length=1,
        max_length=MAX_SHEET_TILES,
        description="partial scenes merged onto the base, one tile each (at most FACET_MAX_SHEET_TILES)",
    )
    columns: int | None = Field(None, ge=1, le=64, description="default: ceil(sqrt(tiles))")
    gap: int = Field(4, ge=0, le=256, description="pixels between tiles (background colour)")


def tile_count(sheet: SheetRequest, max_tiles: int) -> tuple[int, str]:
    """The sheet's tiles counted from the request, before any is expanded; (count, the field that
    gives them). 422 naming that field when there are none or more than ``max_tiles``."""
    if (sheet.vary is None) == (sheet.variations is None):
        raise FacetError("give exactly one of vary or variations", 422, "vary")
    if sheet.vary is not None:
        count, where = len(sheet.vary.values), "vary.values"
    else:
        count, where = len(sheet.variations or []), "variations"
    if not 1 <= count <= max_tiles:
        raise FacetError(f"{where}: {count} tiles; a sheet has 1 to {max_tiles} (FACET_MAX_SHEET_TILES)",
                         422, where)
    return count, where


def sheet_scenes(
    sheet: SheetRequest, max_tiles: int, check_limits: Callable[[Scene, str], None]
) -> list[Scene]:
    """One validated scene per tile; all tiles share the output settings. The tiles are counted
    (``tile_count``) before one is expanded."""
    _, where = tile_count(sheet, max_tiles)
    if sheet.vary is not None:
        changes = [nested(sheet.vary.field, v) for v in sheet.vary.values]
    else:
        changes = list(sheet.variations or [])
    scenes: list[Scene] = []
    for i, change in enumerate(changes):
        try:
            scene = Scene.model_validate(deep_merge(sheet.scene, change))
        except ValidationError as exc:
            raise validation_error(exc, f"{where}[{i}]") from None
        check_limits(scene, f"{where}[{i}]")
        if scenes and scene.output != scenes[0].output:
            raise FacetError(
                f"{where}[{i}]: every tile must have the same output settings", 422, f"{where}[{i}].output"
            )
        scenes.append(scene)
    return scenes


def sheet_columns(sheet: SheetRequest, scenes: list[Scene], max_pixels: int) -> int:
    """The grid's column count (default: about the square root); 422 if the sheet is over max_pixels."""
    columns = sheet.columns or max(1, round(len(scenes) ** 0.5 + 0.4999))
    columns = min(columns, len(scenes))
    rows = -(-len(scenes) // columns)
    out = scenes[0].output
    width, height = (
        columns * out.width + (columns - 1) * sheet.gap,
        rows * out.height + (rows - 1) * sheet.gap,
    )
    if width * height > max_pixels:
        raise FacetError(
            f"the sheet would be {width}x{height}, over the limit of {max_pixels} pixels", 422, "variations"
        )
    return columns
