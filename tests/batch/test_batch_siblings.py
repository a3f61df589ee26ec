"""`facet thumbs` on files that come with files beside them: an OBJ with its MTL and a .gltf with
its .bin render in their own colours, a missing MTL is a note in the manifest, and editing an
MTL re-renders its OBJ on the next run (the source digest covers the MTL)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image

from app.batch.manifest import read_records
from app.cli.main import main
from tests.mesh.test_materials import TWO_MTL, TWO_OBJ, two_primitive_gltf

ARGS = ["--size", "96", "--views", "front", "--no-progress", "--samples", "1"]


def folder_of_pairs(root: Path) -> Path:
    src = root / "models"
    src.mkdir()
    (src / "two.obj").write_text(TWO_OBJ)
    (src / "two.mtl").write_text(TWO_MTL)
    (src / "lost.obj").write_text(TWO_OBJ.replace("two.mtl", "lost.mtl"))
    document, binary = two_primitive_gltf()
    document["buffers"][0]["uri"] = "pair.bin"
    (src / "pair.gltf").write_text(json.dumps(document))
    (src / "pair.bin").write_bytes(binary)
    return src


def colours(path: Path) -> dict[str, int]:
    """Pixels that are clearly red, green or blue (one channel well above the two others)."""
    rgb = np.asarray(Image.open(path).convert("RGB")).astype(int)
    counts = {}
    for index, name in enumerate(("red", "green", "blue")):
        others = np.delete(rgb, index, axis=2).max(axis=2)
        counts[name] = int(((rgb[..., index] > 40) & (rgb[..., index] > 3 * others + 10)).sum())
    return counts


def test_obj_with_mtl_and_gltf_with_bin_in_one_folder(tmp_path: Path) -> None:
    src, out = folder_of_pairs(tmp_path), tmp_path / "thumbs"
    assert main(["thumbs", str(src), "-o", str(out), *ARGS]) == 0
    assert sorted(p.name for p in out.glob("*.png")) == ["lost.png", "pair.png", "two.png"]
    for name in ("two.png", "pair.png"):  # each part in its file's colour
        seen = colours(out / name)
        assert seen["red"] > 50 and seen["blue"] > 50 and seen["green"] == 0, (name, seen)
    lost = colours(out / "lost.png")  # no MTL: the scene's grey
    assert lost["red"] == lost["blue"] == 0
    records = {Path(r.source).name: r for r in read_records(out / "manifest.jsonl").values()}
    assert len(records) == 3 and all(r.status == "ok" for r in records.values())
    assert any("lost.mtl" in note for note in records["lost.obj"].notes)
    # its MTL's one note: blue's d 0.5, which Facet draws opaque (docs/formats.md, MTL Tr/d)
    opaque = "material 'blue' is partly transparent (d 0.5, Tr None): drawn opaque"
    assert records["two.obj"].notes == [opaque]
    assert "+parts" in (records["two.obj"].variant or "")
    assert "+parts" not in (records["lost.obj"].variant or "")


def test_editing_the_mtl_renders_the_obj_again(tmp_path: Path) -> None:
    src, out = folder_of_pairs(tmp_path), tmp_path / "thumbs"
    assert main(["thumbs", str(src / "two.obj"), "-o", str(out), *ARGS]) == 0
    before = read_records(out / "manifest.jsonl")
    assert main(["thumbs", str(src / "two.obj"), "-o", str(out), *ARGS]) == 0
    assert read_records(out / "manifest.jsonl") == before  # up to date: nothing redone
    (src / "two.mtl").write_text(TWO_MTL.replace("Kd 0 0 1", "Kd 0 1 0"))
    assert main(["thumbs", str(src / "two.obj"), "-o", str(out), *ARGS]) == 0
    (after,) = read_records(out / "manifest.jsonl").values()
    (first,) = before.values()
    assert after.source_sha256 != first.source_sha256 and after.png_sha256 != first.png_sha256
    seen = colours(out / "two.png")
    assert seen["green"] > 50 and seen["blue"] == 0 and seen["red"] > 50
