"""A .zip in `facet thumbs`, `facet render` and the Python API: read like a folder, so the image
of a zipped OBJ + MTL (+ texture) is pixel for pixel that of the unzipped folder; a zip of two
meshes gives two thumbnails named ``archive.zip/entry`` (the manifest says so), and `facet render`
and ``render()`` take an entry (without it, several meshes are an error listing them)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from app import render
from app.batch.manifest import read_records
from app.cli.main import main
from tests.mesh.test_archive import model_files, model_zip, two_mesh_zip, write_folder

ARGS = ["--size", "64", "--views", "front", "--no-progress", "--samples", "1"]
FLAT = ["--size", "64", "--samples", "1", "--azimuth", "0", "--elevation", "0"]


def pixels(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGBA"))


def test_thumbs_of_a_zip_equal_those_of_its_folder_and_name_each_entry(tmp_path: Path) -> None:
    src = write_folder(tmp_path / "src", model_files())
    (src / "models.zip").write_bytes(two_mesh_zip())
    out = tmp_path / "out"
    assert main(["thumbs", str(src), "-o", str(out), *ARGS]) == 0
    zipped, folder = out / "models.zip/model/parts.png", out / "model/parts.png"
    assert (pixels(zipped) == pixels(folder)).all()  # exactly the same image
    assert len(np.unique(pixels(folder).reshape(-1, 4), axis=0)) >= 3  # background, red and blue at least
    assert (out / "models.zip/q/quad.png").is_file()
    records = {r.output: r for r in read_records(out / "manifest.jsonl").values()}
    assert {"models.zip/model/parts.png", "models.zip/q/quad.png", "model/parts.png"} <= set(records)
    assert records["models.zip/model/parts.png"].status == "ok"
    # the zip entry and the folder hash the same content (the mesh and the MTL it names)
    assert records["models.zip/model/parts.png"].source_sha256 == records["model/parts.png"].source_sha256
    assert main(["thumbs", str(src), "-o", str(out), *ARGS]) == 0  # nothing changed: all skipped
    again = {r.output: r for r in read_records(out / "manifest.jsonl").values()}
    assert again["models.zip/q/quad.png"].source_sha256 == records["models.zip/q/quad.png"].source_sha256


def test_a_bad_zip_is_one_failed_job_with_its_reason(tmp_path: Path) -> None:
    src = tmp_path / "src"
    src.mkdir()
    (src / "broken.zip").write_bytes(model_zip()[:100])
    out = tmp_path / "out"
    assert main(["thumbs", str(src), "-o", str(out), *ARGS]) == 1
    [record] = read_records(out / "manifest.jsonl").values()
    assert record.status == "failed" and "truncated or damaged" in (record.reason or "")


def test_render_a_zip_like_its_folder_and_entry_choice(tmp_path: Path, capsys) -> None:
    src = write_folder(tmp_path / "src", model_files())
    one, two = tmp_path / "one.zip", tmp_path / "two.zip"
    one.write_bytes(model_zip())
    two.write_bytes(two_mesh_zip())
    assert main(["render", str(one), "-o", str(tmp_path / "zip.png"), *FLAT]) == 0
    assert main(["render", str(src / "model/parts.obj"), "-o", str(tmp_path / "dir.png"), *FLAT]) == 0
    assert (pixels(tmp_path / "zip.png") == pixels(tmp_path / "dir.png")).all()
    rgb = pixels(tmp_path / "dir.png")[..., :3].reshape(-1, 3).astype(int)
    assert {(255, 0, 0), (0, 0, 255)} <= {tuple(p) for p in rgb}  # ambient-lit file colours, not grey
    assert main(["render", str(two), "-o", str(tmp_path / "x.png"), *FLAT]) == 2
    error = capsys.readouterr().err
    assert "2 meshes" in error and "model/parts.obj" in error and "q/quad.gltf" in error
    assert not (tmp_path / "x.png").exists()
    assert main(["render", str(two), "--entry", "model/parts.obj", "-o", str(tmp_path / "e.png"), *FLAT]) == 0
    assert (pixels(tmp_path / "e.png") == pixels(tmp_path / "dir.png")).all()


def test_the_python_api_renders_a_zip_entry_as_its_folder(tmp_path: Path) -> None:
    src = write_folder(tmp_path / "src", model_files())
    two = tmp_path / "two.zip"
    two.write_bytes(two_mesh_zip())
    look = {"size": 64, "samples": 1, "azimuth": 0, "elevation": 0}
    zipped = render(two, entry="model/parts.obj", **look).to_numpy()
    assert (zipped == render(src / "model/parts.obj", **look).to_numpy()).all()
    assert (render(two.read_bytes(), entry="model/parts.obj", **look).to_numpy() == zipped).all()
