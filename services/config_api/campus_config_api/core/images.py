"""Floor-plan images: what an uploaded file is, from its bytes (never from the client's Content-Type), and
the calibration that places it on the campus map. Pure: no I/O."""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from campus_config_api.core.errors import FieldProblem, InvalidConfigError

#: Largest side accepted, pixels (a floor plan needs no more; bigger files are refused by size anyway).
MAX_SIDE_PX = 16_384
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
JPEG_MAGIC = b"\xff\xd8\xff"
#: JPEG start-of-frame markers (baseline, progressive, ...), which carry the height and width.
JPEG_SOF = frozenset({0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF})


@dataclass(frozen=True, slots=True)
class ImageInfo:
    content_type: str
    width_px: int
    height_px: int


class InvalidImageError(InvalidConfigError):
    """The upload is not a PNG, JPEG or WebP image we can read the size of."""

    title = "Invalid image"
    slug = "invalid-image"

    def __init__(self, message: str) -> None:
        super().__init__(message, (FieldProblem("(document)", message),))


def _checked(content_type: str, width: int, height: int) -> ImageInfo:
    if not (0 < width <= MAX_SIDE_PX and 0 < height <= MAX_SIDE_PX):
        raise InvalidImageError(f"image size {width}x{height} px is outside 1..{MAX_SIDE_PX} px a side")
    return ImageInfo(content_type, width, height)


def _png(data: bytes) -> ImageInfo:
    if len(data) < 24 or data[12:16] != b"IHDR":
        raise InvalidImageError("a PNG without its IHDR header")
    width, height = struct.unpack(">II", data[16:24])
    return _checked("image/png", width, height)


def _jpeg(data: bytes) -> ImageInfo:
    i = 2
    while i + 4 <= len(data):
        if data[i] != 0xFF:
            raise InvalidImageError("a damaged JPEG (no marker where one should be)")
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:  # markers without a length
            i += 2
            continue
        (length,) = struct.unpack(">H", data[i + 2 : i + 4])
        if marker in JPEG_SOF:
            if i + 9 > len(data):
                break
            height, width = struct.unpack(">HH", data[i + 5 : i + 9])
            return _checked("image/jpeg", width, height)
        if marker == 0xD9 or length < 2:
            break
        i += 2 + length
    raise InvalidImageError("a JPEG without a frame header (its size is unknown)")


def _webp(data: bytes) -> ImageInfo:
    chunk = data[12:16]
    if chunk == b"VP8X" and len(data) >= 30:
        width = 1 + int.from_bytes(data[24:27], "little")
        height = 1 + int.from_bytes(data[27:30], "little")
        return _checked("image/webp", width, height)
    if chunk == b"VP8L" and len(data) >= 25 and data[20] == 0x2F:
        bits = int.from_bytes(data[21:25], "little")
        return _checked("image/webp", (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1)
    if chunk == b"VP8 " and len(data) >= 30 and data[23:26] == b"\x9d\x01\x2a":
        width, height = struct.unpack("<HH", data[26:30])
        return _checked("image/webp", width & 0x3FFF, height & 0x3FFF)
    raise InvalidImageError("a WebP whose size cannot be read")


def sniff_image(data: bytes) -> ImageInfo:
    """The type and size of a PNG, JPEG or WebP image, from its bytes.

    Raises:
        InvalidImageError: anything else (SVG is refused on purpose: it can carry script).
    """
    if data.startswith(PNG_MAGIC):
        return _png(data)
    if data.startswith(JPEG_MAGIC):
        return _jpeg(data)
    if len(data) >= 16 and data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return _webp(data)
    raise InvalidImageError("not a PNG, JPEG or WebP image")


@dataclass(frozen=True, slots=True)
class PlanPlacement:
    """Where an image lies on the campus map: its top-left corner at ``origin_m``, its width ``width_m``
    metres along the direction ``rotation_deg`` (clockwise from the map's x axis, as drawn), its height in
    proportion to the image's."""

    origin_m: tuple[float, float]
    width_m: float
    rotation_deg: float

    def to_map(self, u: float, v: float, aspect_hw: float) -> tuple[float, float]:
        """Map metres of the image point (u, v), normalised [0, 1] (x right, y down)."""
        a = math.radians(self.rotation_deg)
        x, y = u * self.width_m, v * self.width_m * aspect_hw
        return (
            self.origin_m[0] + x * math.cos(a) - y * math.sin(a),
            self.origin_m[1] + x * math.sin(a) + y * math.cos(a),
        )
