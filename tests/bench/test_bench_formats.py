"""``facet bench formats --quick``: one row per scene, size and encoding, with the PNG exact,
lossless WebP exact and smaller, and each lossy format smaller still with a bounded error."""

from __future__ import annotations

import json
from pathlib import Path

from app.cli.main import main


def test_formats_quick(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["bench", "formats", "--quick", "--frames", "1", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert text.startswith("machine: ") and "encode ms" in text and "webp lossless" in text
    document = json.loads((tmp_path / "formats.json").read_text())
    assert document["bench"] == "formats" and document["settings"]["quick"] is True
    rows = document["rows"]
    assert {(r["scene"], r["size"]) for r in rows} == {("lecture", 256), ("studio", 256)}
    for scene in ("lecture", "studio"):
        by_format = {r["format"]: r for r in rows if r["scene"] == scene}
        assert list(by_format) == ["png", "webp lossless", "webp q90", "avif q80", "jpeg q90"]
        assert by_format["png"]["max"] == 0 and by_format["webp lossless"]["max"] == 0
        assert by_format["webp lossless"]["bytes"] < by_format["png"]["bytes"]
        for lossy in ("webp q90", "avif q80", "jpeg q90"):
            row = by_format[lossy]
            assert row["bytes"] < by_format["png"]["bytes"] and 0 < row["max"] <= 48 and row["rmse"] <= 3.0
            assert row["encode_ms"] > 0
