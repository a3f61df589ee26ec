"""Images: tone mapping, quantisation, contact sheets and PNG encoding (pure numpy/zlib)."""

from app.image.png import decode_png, encode_png
from app.image.sheet import compose_sheet
from app.image.tone import clamp_to_8bit, plain_8bit, quantize, tone_map, unpremultiply

__all__ = ["clamp_to_8bit", "compose_sheet", "decode_png", "encode_png", "plain_8bit", "quantize", "tone_map",
           "unpremultiply"]
