"""The image format of a render by content negotiation (RFC 9110 §12.5.1), for requests whose
scene leaves ``output.format`` unset.

Each format's quality is the q of the most specific media range of ``Accept`` that matches it
(``image/webp`` over ``image/*`` over ``*/*``). The highest q wins; a tie goes to a format the
client named itself, then to the server's order: AVIF, WebP, PNG, JPEG among named formats, PNG
first among those only a wildcard allows (``*/*`` alone, or no ``Accept`` at all, is PNG). A
16-bit output can only be PNG; a transparent one never JPEG. Nothing acceptable: 406.
"""

from __future__ import annotations

from starlette.requests import Request

from app.common.errors import FacetError
from app.image.encode import MEDIA_TYPES, available
from app.scene import Output, Scene

NAMED_ORDER = ("avif", "webp", "png", "jpeg")  # preference among formats the client names
WILDCARD_ORDER = ("png", "webp", "avif", "jpeg")  # preference among formats a wildcard allows
VARY = {"Vary": "Accept"}  # on every answer whose format Accept chose (and on its 406)
MAX_RANGES = 64  # media ranges read from one Accept header (the rest are ignored)


def parse_accept(header: str) -> dict[str, float]:
    """``Accept`` -> media range (lower case, parameters other than q dropped) -> q in [0, 1];
    a malformed q counts as 0 (not acceptable), a range given twice keeps its first q."""
    ranges: dict[str, float] = {}
    for item in header.split(",")[:MAX_RANGES]:
        media_range, *params = (part.strip() for part in item.split(";"))
        if not media_range:
            continue
        q = 1.0
        for param in params:
            name, _, value = param.partition("=")
            if name.strip().lower() == "q":
                try:
                    q = min(max(float(value.strip()), 0.0), 1.0)
                except ValueError:
                    q = 0.0
                q = q if q == q else 0.0  # NaN
        ranges.setdefault(media_range.lower(), q)
    return ranges


def _quality(media_type: str, ranges: dict[str, float]) -> tuple[float, bool]:
    """(q, named): the q of the most specific range matching ``media_type``; named when the
    client wrote the type itself."""
    if media_type in ranges:
        return ranges[media_type], True
    kind = media_type.split("/")[0]
    for wildcard in (f"{kind}/*", "*/*"):
        if wildcard in ranges:
            return ranges[wildcard], False
    return 0.0, False


def candidates(output: Output) -> tuple[str, ...]:
    """The formats that can hold this output and this server can write: PNG alone for 16 bits;
    no JPEG with alpha."""
    if output.bits == 16:
        return ("png",)
    return tuple(f for f in NAMED_ORDER if available(f) and not (f == "jpeg" and output.transparent))


def negotiate(accept: str | None, output: Output) -> str:
    """The format to send for ``Accept`` (None or empty: PNG). Raises a 406 FacetError naming
    the ``accept`` header and the types this output can be sent as."""
    allowed = candidates(output)
    if not accept or not accept.strip():
        return "png"
    ranges = parse_accept(accept)
    ranked = []
    for image_format in allowed:
        q, named = _quality(MEDIA_TYPES[image_format], ranges)
        if q > 0.0:
            order = NAMED_ORDER if named else WILDCARD_ORDER
            ranked.append((-q, not named, order.index(image_format), image_format))
    if not ranked:
        types = ", ".join(MEDIA_TYPES[f] for f in allowed)
        raise FacetError(f"accept: none of the image types this render can be sent as is acceptable "
                         f"({types})", 406, "accept", dict(VARY))
    return min(ranked)[3]


def with_format(scene: Scene, image_format: str) -> Scene:
    """``scene`` writing ``image_format`` (a value ``negotiate`` chose for its output)."""
    output = scene.output.model_copy(update={"format": image_format})
    return scene.model_copy(update={"output": output})


def negotiated(request: Request, scenes: list[Scene]) -> tuple[list[Scene], bool]:
    """The scenes with the format resolved, and whether ``Accept`` chose it (the response then
    varies by Accept). A scene that names its format keeps it; all scenes share the first's."""
    output = scenes[0].output
    if output.format is not None:
        return scenes, False
    image_format = negotiate(request.headers.get("accept"), output)
    return [with_format(scene, image_format) for scene in scenes], True
