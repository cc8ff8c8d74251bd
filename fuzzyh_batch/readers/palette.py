"""False-colour thermal images back to a temperature scale.

Thermal cameras and their desktop tools often save frames through a colour palette (FLIR's
rainbow, rainbow HC, iron; OpenCV's jet, turbo, inferno) rather than as grey levels. On such
images brightness does not follow temperature (on a rainbow palette yellow is brighter than the
warmer red), so a plain grey conversion makes warm people darker than a cooler wall. A palette
is a path through colour space from cold to hot; each pixel is given the position along that
path of the palette colour nearest to it, 0 (coldest) to 255 (hottest): a white-hot grey image
of the scene's temperatures.

The nearest palette entry is looked up in a table over the colour cube quantised to 5 bits a
channel (32 768 cells), built once per palette; decoding a frame is one table look-up per pixel.
``auto`` picks, among the known palettes and grey, the one whose colours lie closest to the
image's own (median distance over a sample of its pixels).

The two FLIR palettes were sampled from the colour scales that the cameras drew into their
photos (the FLIR i60's "rainbow" in Wikimedia Commons' "Infrared image of people in the
laboratory", the FLIR E30bx's "rainbow HC" in "Thermographie de rue"): the scale averaged across
its width, smoothed over three samples along it, 35 evenly spaced stops. The OpenCV ones are
OpenCV's own colour maps.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

# name -> stops from cold to hot, RGB
FLIR_STOPS: dict[str, tuple[tuple[int, int, int], ...]] = {
    "rainbow": (
        (14, 17, 52), (17, 14, 87), (15, 31, 92), (23, 46, 132), (16, 60, 138), (16, 71, 154), (15, 83, 172),
        (18, 93, 190), (16, 101, 206), (19, 113, 202), (21, 126, 192), (26, 135, 162), (37, 142, 117),
        (69, 159, 75), (108, 169, 48), (137, 185, 26), (161, 194, 14), (186, 199, 16), (207, 196, 20),
        (217, 192, 21), (220, 187, 24), (229, 171, 26), (235, 154, 32), (232, 135, 34), (228, 100, 54),
        (231, 68, 54), (229, 43, 61), (226, 36, 82), (222, 50, 86), (223, 77, 101), (224, 107, 118),
        (230, 131, 133), (232, 166, 156), (232, 192, 167), (226, 211, 206),
    ),
    "rainbow-hc": (
        (47, 24, 47), (89, 23, 82), (135, 21, 134), (180, 16, 180), (205, 16, 212), (159, 22, 197),
        (119, 21, 183), (62, 26, 170), (27, 30, 161), (23, 73, 167), (11, 118, 181), (13, 158, 198),
        (21, 195, 202), (17, 176, 161), (12, 152, 120), (18, 120, 73), (22, 98, 30), (36, 107, 19),
        (86, 127, 16), (129, 151, 15), (158, 181, 10), (193, 191, 22), (189, 153, 12), (163, 117, 12),
        (145, 76, 20), (136, 35, 18), (144, 29, 31), (158, 36, 39), (176, 44, 48), (194, 53, 56),
        (199, 73, 71), (208, 106, 114), (212, 142, 140), (201, 184, 178), (224, 206, 214),
    ),
}
OPENCV_MAPS = {"jet": cv2.COLORMAP_JET, "turbo": cv2.COLORMAP_TURBO, "inferno": cv2.COLORMAP_INFERNO}
PALETTE_NAMES = ("grey", *FLIR_STOPS, *OPENCV_MAPS)
QUANT_BITS = 5  # colour cube cells of 8 levels a channel: at most 7 levels from the cell's centre
AUTO_SAMPLE_STEP = 4  # auto: every 4th row and column
OVERLAY_DISTANCE = 40.0  # RGB levels from every palette colour: text or a logo, not a temperature (JPEG noise is ~10)


def palette_colours(name: str) -> np.ndarray:
    """The 256 colours (RGB, float) of a named palette from cold to hot."""
    if name == "grey":
        ramp = np.arange(256, dtype=np.float64)
        return np.stack([ramp, ramp, ramp], axis=1)
    if name in OPENCV_MAPS:
        bgr = cv2.applyColorMap(np.arange(256, dtype=np.uint8).reshape(-1, 1), OPENCV_MAPS[name])
        return bgr.reshape(256, 3)[:, ::-1].astype(np.float64)
    if name in FLIR_STOPS:
        return colours_from_stops(FLIR_STOPS[name])
    raise ValueError(f"unknown palette {name!r}: one of {', '.join(PALETTE_NAMES)}")


def colours_from_stops(stops) -> np.ndarray:
    """256 colours linearly interpolated between evenly spaced RGB stops (cold first)."""
    stops = np.asarray(stops, dtype=np.float64).reshape(-1, 3)
    if len(stops) < 2:
        raise ValueError("a palette needs at least two colour stops")
    at = np.linspace(0.0, 1.0, len(stops))
    t = np.linspace(0.0, 1.0, 256)
    return np.stack([np.interp(t, at, stops[:, c]) for c in range(3)], axis=1)


class PaletteDecoder:
    """Decodes images of one palette (RGB colours cold to hot) to white-hot grey levels."""

    def __init__(self, colours: np.ndarray):
        self.colours = np.asarray(colours, dtype=np.float64)
        self.index, self.distance = _cube_tables(self.colours.round(3).tobytes())

    @classmethod
    def named(cls, name: str) -> "PaletteDecoder":
        return _named_decoder(name)

    def cells(self, bgr: np.ndarray) -> np.ndarray:
        """Colour cube cell of each pixel of a BGR uint8 image (int32)."""
        shift = 8 - QUANT_BITS
        b, g, r = (bgr[..., c].astype(np.int32) >> shift for c in range(3))
        return (r << (2 * QUANT_BITS)) | (g << QUANT_BITS) | b

    def decode(self, bgr: np.ndarray) -> np.ndarray:
        """Grey levels (uint8, 0 coldest .. 255 hottest) of a BGR uint8 image."""
        return self.index[self.cells(bgr)]

    def misfit(self, bgr: np.ndarray) -> float:
        """Median distance (RGB levels) from a sample of the image's pixels to the palette."""
        sample = bgr[::AUTO_SAMPLE_STEP, ::AUTO_SAMPLE_STEP]
        return float(np.median(self.distance[self.cells(sample)]))


def decode_colour(bgr: np.ndarray, palette: str = "auto", stops=None, overlay_distance: float = OVERLAY_DISTANCE) -> np.ndarray:
    """A BGR uint8 false-colour image as white-hot grey levels (uint8, 0 coldest).

    ``palette`` names one of :data:`PALETTE_NAMES` or is ``auto``; ``stops`` (RGB colours, cold
    to hot) override it. A grey image (or palette ``grey``) is converted as it is. Otherwise
    the decoded image is median-filtered over 3 x 3 pixels (JPEG stores colour at half
    resolution: at sharp edges it makes colours of no palette entry, which decode to stray
    hot or cold pixels), and pixels farther than ``overlay_distance`` RGB levels from every
    palette colour (text, logos, cursors drawn over the scene; 0 = keep them) are filled in
    from their surroundings (:func:`fill_from_around`)."""
    if bgr.dtype != np.uint8 or bgr.ndim != 3 or bgr.shape[2] != 3:
        raise ValueError(f"false-colour decoding needs an 8-bit 3-channel image, got {bgr.dtype} {bgr.shape}")
    if stops is not None:
        decoder = PaletteDecoder(colours_from_stops(stops))
    else:
        if palette == "auto":
            palette = choose_palette(bgr)
        if palette == "grey":
            return cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
        decoder = PaletteDecoder.named(palette)
    cells = decoder.cells(bgr)
    grey = cv2.medianBlur(decoder.index[cells], 3)
    if overlay_distance > 0:
        overlay = (decoder.distance[cells] > overlay_distance).astype(np.uint8)
        if overlay.any():
            overlay = cv2.dilate(overlay, np.ones((3, 3), np.uint8))  # and the JPEG ringing around it
            grey = fill_from_around(grey, overlay)
    return grey


def fill_from_around(grey: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``grey`` (uint8) with the pixels where ``mask`` is non-zero filled in from outside,
    a ring at a time: each pixel next to known ones (3 x 3) gets their mean, then counts as
    known. Every step is the same in every direction, so the fill of a mirrored or transposed
    image is the mirrored or transposed fill (OpenCV's inpainting marches in scan order and is
    not: on a mirrored photo it leaves grey levels up to 40 apart, enough to move a detector's
    thresholds); and it is a tenth of its cost."""
    grey = grey.copy()
    known = cv2.compare(mask, 0, cv2.CMP_EQ) // 255
    rows, cols = grey.shape
    while True:
        todo = cv2.findNonZero(1 - known)
        if todo is None:
            return grey
        x, y, w, h = cv2.boundingRect(todo)  # the work in the box of what is left, one pixel around
        x0, y0, x1, y1 = max(0, x - 1), max(0, y - 1), min(cols, x + w + 1), min(rows, y + h + 1)
        g, k = grey[y0:y1, x0:x1], known[y0:y1, x0:x1]
        sums = cv2.boxFilter(cv2.multiply(g, k), cv2.CV_16U, (3, 3), normalize=False, borderType=cv2.BORDER_CONSTANT)
        counts = cv2.boxFilter(k, cv2.CV_16U, (3, 3), normalize=False, borderType=cv2.BORDER_CONSTANT)
        ring = (k == 0) & (counts > 0)
        if not ring.any():  # nothing known at all
            return grey
        g[ring] = cv2.divide(sums, np.maximum(counts, 1))[ring]
        k[ring] = 1


def choose_palette(bgr: np.ndarray) -> str:
    """The known palette (or grey) whose colours lie closest to the image's."""
    misfits = {name: PaletteDecoder.named(name).misfit(bgr) for name in PALETTE_NAMES}
    return min(misfits, key=misfits.get)


@lru_cache(maxsize=None)
def _named_decoder(name: str) -> PaletteDecoder:
    return PaletteDecoder(palette_colours(name))


@lru_cache(maxsize=16)
def _cube_tables(colours_bytes: bytes) -> tuple[np.ndarray, np.ndarray]:
    """For every cell of the quantised colour cube (indexed r, g, b): the index (0..255) of the
    nearest of the 256 palette colours, and the distance to it."""
    colours = np.frombuffer(colours_bytes, dtype=np.float64).reshape(-1, 3)
    n = 1 << QUANT_BITS
    centre = (np.arange(n) + 0.5) * (256 / n)
    r, g, b = np.meshgrid(centre, centre, centre, indexing="ij")
    cube = np.stack([r.ravel(), g.ravel(), b.ravel()], axis=1).astype(np.float32)
    pal = colours.astype(np.float32)
    # |c - p|^2 = |c|^2 - 2 c.p + |p|^2, in blocks of cells to bound the memory
    index = np.empty(len(cube), dtype=np.uint8)
    distance = np.empty(len(cube), dtype=np.float32)
    pal_sq = (pal * pal).sum(axis=1)
    scale = 255.0 / max(1, len(pal) - 1)
    for start in range(0, len(cube), 4096):
        block = cube[start : start + 4096]
        d2 = (block * block).sum(axis=1)[:, None] - 2.0 * block @ pal.T + pal_sq[None, :]
        best = np.argmin(d2, axis=1)
        index[start : start + 4096] = np.round(best * scale).astype(np.uint8)
        distance[start : start + 4096] = np.sqrt(np.maximum(d2[np.arange(len(block)), best], 0.0))
    return index, distance
