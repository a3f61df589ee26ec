"""MTL rules for what exporters write (issue 20 item 3): Ns below 1 with Ks > 0 draws no highlight
(MeshLab's ``Ns 0``/``Ks 1``), and ``Tr``/``d`` decide only whether "drawn opaque" is noted
(MeshLab's ``Tr 1`` means opaque)."""

from __future__ import annotations

import pytest

from app.mesh.mtl import file_material, is_opaque, parse_mtl

MESHLAB = """newmtl\ta-super-duper-material\t\t
Ka 0.2 0.2 0.2
Kd 1 1 1
Ks 1 1 1
Tr 1.000000
illum 2
Ns 0.000000
"""


def _material(text: str):
    entries, notes = parse_mtl(text)
    (entry,) = entries.values()
    return entry, file_material(entry, notes), notes


@pytest.mark.parametrize("ns", ["0", "0.5", "0.999"])
def test_ns_below_one_with_ks_has_no_highlight_and_a_note(ns: str) -> None:
    _, material, notes = _material(MESHLAB.replace("Ns 0.000000", f"Ns {ns}"))
    assert material.ks == 0.0
    assert material.specular_color is None
    assert sum("below 1 with Ks > 0" in note for note in notes) == 1
    assert material.diffuse_color == (1.0, 1.0, 1.0) and material.kd == 1.0  # the rest as written


def test_ns_of_one_or_more_keeps_the_highlight() -> None:
    _, material, notes = _material(MESHLAB.replace("Ns 0.000000", "Ns 1"))
    assert material.ks == 1.0 and material.m == 1.0
    assert not any("highlight" in note for note in notes)


def test_ns_zero_with_black_ks_is_not_noted() -> None:
    _, material, notes = _material(MESHLAB.replace("Ks 1 1 1", "Ks 0 0 0"))
    assert material.ks == 0.0
    assert notes == []


@pytest.mark.parametrize(("lines", "opaque"), [
    ("Tr 1", True),  # MeshLab: its Tr is the colour's alpha
    ("Tr 0", True),  # the MTL spec: transparency 0
    ("", True),
    ("d 1", True),
    ("d 1\nTr 0.5", True),  # d wins where given
    ("Tr 0.4", False),
    ("d 0.25", False),
    ("d 0.5\nTr 1", False),
])
def test_dissolve_and_transparency_decide_the_opaque_note(lines: str, opaque: bool) -> None:
    text = MESHLAB.replace("Tr 1.000000\n", lines + "\n").replace("Ns 0.000000", "Ns 10")
    entry, material, notes = _material(text)
    assert is_opaque(entry) is opaque
    assert sum("drawn opaque" in note for note in notes) == (0 if opaque else 1)
    assert material.ks == 1.0  # transparency changes nothing of the model


@pytest.mark.parametrize(("lines", "noted"), [
    ("map_Kd wood grain.png\nmap_Ka wood grain.png", False),  # Ka follows Od's texture: as meant
    ("map_Ka -s 2 2 1 wood grain.png\nmap_Kd wood grain.png", False),  # options skipped, either order
    ("map_Kd wood.png\nmap_Ka dirt.png", True),  # an ambient texture of its own: not sampled
    ("map_Ka dirt.png", True),
    ("map_Kd wood.png\nmap_Ks shine.png", True),
])
def test_map_ka_follows_map_kd_and_other_maps_are_noted(lines: str, noted: bool) -> None:
    entries, _ = parse_mtl(f"newmtl wood\nKd 1 1 1\n{lines}\n")
    assert entries["wood"].unsampled_maps is noted
