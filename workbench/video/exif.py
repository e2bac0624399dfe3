"""The focal length that a photo's EXIF gives, in pixels, where it can be trusted.

A face alone barely shows the focal length (docs/fitting.md, "The fit in 3D"), but a camera writes it
into the photos it takes. EXIF gives it in millimetres, so it becomes pixels only through the sensor's
size:

- ``FocalLengthIn35mmFilm`` (0xA405): the focal length that gives the same angle of view on a 36 x 24
  mm frame, taken along the diagonal: ``f_px = f35 * hypot(w, h) / hypot(36, 24)``;
- else ``FocalLength`` (0x920A) with ``FocalPlaneXResolution`` (0xA20E, pixels per
  ``FocalPlaneResolutionUnit`` of the sensor): ``f_px = f_mm * pixels per mm``.

Both hold only for the frame that the camera wrote. Photos are often cropped or scaled afterwards, and
the tags then go stale (of the three photos in ../shared/data with a focal length, one was scaled down
and cropped, and two are crops of shapes no camera makes). So the focal length is used only where
the EXIF's own image size (``ExifImageWidth`` / ``ExifImageHeight``) is the decoded image's, either way
round, and the frame has a camera's shape (1:1, 4:3, 3:2 or 16:9). Otherwise :func:`exif_focal` says
why it is not used. Pillow reads the tags.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

__all__ = ["ExifFocal", "exif_focal", "CAMERA_ASPECTS"]

#: Frame shapes (long side / short side) that cameras write; a photo of another shape was cropped.
CAMERA_ASPECTS = (1.0, 4 / 3, 3 / 2, 16 / 9)
_ASPECT_TOLERANCE = 0.01
_EXIF_IFD, _F35, _F_MM, _WIDTH, _HEIGHT, _PLANE_X, _PLANE_UNIT = 0x8769, 0xA405, 0x920A, 0xA002, 0xA003, 0xA20E, 0xA210
#: Millimetres per FocalPlaneResolutionUnit (EXIF 2.3: 2 inch, 3 cm, 4 mm, 5 micrometre; 1 "none" means inch).
_UNIT_MM = {1: 25.4, 2: 25.4, 3: 10.0, 4: 1.0, 5: 0.001}


@dataclass(frozen=True)
class ExifFocal:
    """What a photo's EXIF says of its focal length.

    Attributes
    ----------
    pixels : float or None
        The focal length in pixels of the decoded image; None where the EXIF cannot be trusted for it.
    note : str
        How it was found (``"35 mm equivalent 28 mm"``), or why it is not used.
    """

    pixels: float | None
    note: str


def exif_focal(path: str | os.PathLike, size: tuple) -> ExifFocal | None:
    """The focal length in pixels from the EXIF of the image ``path``, decoded as ``size`` = (w, h) pixels.

    Returns
    -------
    ExifFocal or None
        None where the file has no EXIF focal length at all (or is not an image Pillow reads).
    """
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            tags = im.getexif().get_ifd(_EXIF_IFD)
    except (OSError, UnidentifiedImageError, SyntaxError, ValueError):
        return None
    f35, f_mm = _number(tags.get(_F35)), _number(tags.get(_F_MM))
    if not f35 and not f_mm:
        return None
    w, h = int(size[0]), int(size[1])
    said = (int(_number(tags.get(_WIDTH)) or 0), int(_number(tags.get(_HEIGHT)) or 0))
    if not all(said):
        return ExifFocal(None, "the EXIF does not say the size of the camera's frame, so a crop cannot be told")
    if sorted(said) != sorted((w, h)):
        return ExifFocal(None, f"the image is {w}x{h} but its EXIF describes a {said[0]}x{said[1]} frame: "
                               f"scaled or cropped since")
    aspect = max(w, h) / min(w, h)
    if min(abs(aspect / a - 1.0) for a in CAMERA_ASPECTS) > _ASPECT_TOLERANCE:
        return ExifFocal(None, f"{w}x{h} is not the shape of a camera's frame (1:1, 4:3, 3:2, 16:9): cropped")
    if f35:
        return ExifFocal(f35 * math.hypot(w, h) / math.hypot(36.0, 24.0), f"35 mm equivalent {f35:g} mm")
    res, unit = _number(tags.get(_PLANE_X)), _UNIT_MM.get(int(_number(tags.get(_PLANE_UNIT)) or 2))
    if not res or unit is None:
        return ExifFocal(None, f"a focal length of {f_mm:g} mm, but no 35 mm equivalent or sensor resolution "
                               f"to turn it into pixels")
    return ExifFocal(f_mm * res / unit, f"{f_mm:g} mm at {res / unit:.1f} pixels per mm of the sensor")


def _number(value) -> float | None:
    """An EXIF rational or integer as a float (None where absent or not a number)."""
    try:
        return float(value) if value is not None else None
    except (TypeError, ValueError, ZeroDivisionError):
        return None
