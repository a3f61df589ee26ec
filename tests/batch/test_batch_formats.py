"""Batch thumbnails in the other image formats: ``facet thumbs --format`` (or the scene's
``output.format``) names the files by the format, writes them in it, and the manifest records it;
a rerun skips them like PNGs."""

from __future__ import annotations

import json
from pathlib import Path, PurePosixPath

import numpy as np
import trimesh
from PIL import Image

from app.batch.manifest import read_records
from app.batch.plan import Source, name_outputs, view_scene
from app.batch.runner import thumbnails
from app.cli.main import main
from app.image.encode import decode_image
from app.mesh import load_mesh
from app.pipeline import render_png
from app.scene import Scene

SIZE = 40


def _sources(folder: Path) -> list[Path]:
    folder.mkdir(parents=True)
    paths = [folder / "box.stl", folder / "ball.ply"]
    trimesh.creation.box().export(paths[0])
    trimesh.creation.icosphere(subdivisions=1).export(paths[1])
    return paths


def test_thumbs_format_names_writes_and_records_it(tmp_path: Path) -> None:
    src, out = tmp_path / "src", tmp_path / "out"
    _sources(src)
    argv = ["thumbs", str(src), "-o", str(out), "--size", str(SIZE), "--samples", "1", "--format", "avif",
            "--views", "iso,top", "--no-progress"]
    assert main(argv) == 0
    written = sorted(p.name for p in out.iterdir() if p.name != "manifest.jsonl")
    assert written == ["ball.iso.avif", "ball.top.avif", "box.iso.avif", "box.top.avif"]
    records = read_records(out / "manifest.jsonl")
    for name in written:
        with Image.open(out / name) as image:
            assert (image.format, image.size) == ("AVIF", (SIZE, SIZE))
        assert records[name].format == "avif" and records[name].png_bytes == (out / name).stat().st_size
    lines = [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines()]
    assert {line["format"] for line in lines} == {"avif"}
    summary = thumbnails([src], out, scene=Scene.model_validate({"preset": "studio", "output": {
        "width": SIZE, "height": SIZE, "samples": 1, "format": "avif"}}), views="iso,top", progress=False)
    assert (summary.succeeded, summary.skipped) == (0, 4)  # the same thumbnails: nothing to redo


def test_lossless_webp_thumbnail_equals_the_png_render(tmp_path: Path, renderer) -> None:  # type: ignore[no-untyped-def]
    src, out = tmp_path / "src", tmp_path / "out"
    box = _sources(src)[0]
    lossless = {"width": SIZE, "height": 32, "format": "webp", "lossless": True}
    scene = Scene.model_validate({"output": lossless})
    summary = thumbnails([box], out, scene=scene, views="front", progress=False)
    assert (summary.succeeded, summary.failed) == (1, 0)
    as_png = Scene.model_validate({"output": {"width": SIZE, "height": 32}})
    expected = render_png(renderer, view_scene(as_png, "front"), load_mesh(box))
    assert expected.format == "png"
    assert np.array_equal(decode_image((out / "box.webp").read_bytes()), decode_image(expected.png))


def test_output_names_take_the_format_suffix() -> None:
    sources = [Source(Path("/m/a.stl"), PurePosixPath("a.stl"))]
    assert name_outputs(sources, ["iso"], ".jpg") == [{"iso": "a.jpg"}]
    assert name_outputs(sources, ["iso", "top"], ".webp") == [{"iso": "a.iso.webp", "top": "a.top.webp"}]
