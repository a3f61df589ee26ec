"""Write issue 21's big meshes as binary STL (not committed data: 65 MB each at 1.3 M triangles).

    .venv/bin/python bench/big_meshes.py OUT_DIR [NAME ...]

Names are bench/peers/runner.py's MESHES (default: its BIG_MESHES, the icosphere of 1.31 M
triangles smooth, scan-like with noise of 0.2 mean edge lengths along the normal, and
pathological with noise of 5 edge lengths). The same generator makes `facet bench peers
--meshes ico1m,ico1m-scan,ico1m-noisy` rows, so a file written here is the file measured there.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent / "peers"))
import runner  # noqa: E402


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__, file=sys.stderr)
        return 2
    out = Path(argv[0])
    out.mkdir(parents=True, exist_ok=True)
    for name, info in runner.write_meshes(out, argv[1:] or runner.BIG_MESHES).items():
        print(f"{name}: {info['triangles']} triangles -> {info['path']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
