"""One 256-colour palette for every frame of a GIF, and an exact nearest-colour mapping onto it.

Pillow quantises each RGB frame of a GIF on its own (median cut, about 0.2 s for a Fig. 5
frame at the default size, most of the writing time), and each frame's palette differs a
little, so flat areas flicker between frames. Fig. 5's colours barely change over an episode
(the same arena, colour maps and text), so one palette, made once, serves every frame: the
caller's ``fixed`` colours (flat fills, text, colour-map levels) and the samples' most frequent
other colours exactly, the remaining entries from a median cut of a few sample frames.
Pillow's own mapping onto a given palette looks colours up at reduced precision (white came
out light grey); `PaletteMapper` finds each distinct colour's nearest entry (squared RGB
distance, first entry on ties) once and caches it in a table over all 2^24 colours, so a
frame costs a few table look-ups.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence

import numpy as np
from PIL import Image

PALETTE_SIZE = 256


def _most_frequent(packed: np.ndarray, count: int, exclude: np.ndarray) -> np.ndarray:
    """The ``count`` most frequent of the ``packed`` colours not in ``exclude``, as (count, 3)
    RGB (ties: the smaller packed value first)."""
    colours, counts = np.unique(packed, return_counts=True)
    keep = ~np.isin(colours, exclude)
    colours, counts = colours[keep], counts[keep]
    order = np.argsort(-counts, kind="stable")[:count]
    return _unpacked(colours[order])


def shared_palette(
    samples: Sequence[Image.Image], fixed: Iterable[tuple[int, int, int]], frequent: int = 128
) -> np.ndarray:
    """(256, 3) uint8: the distinct ``fixed`` colours, then the ``frequent`` most frequent other
    colours of the RGB ``samples`` (thin lines and pale tints that a median cut would merge
    away), then a median cut of every other sample pixel into the entries left."""
    exact = np.asarray(list(dict.fromkeys(tuple(int(v) for v in c) for c in fixed)), np.uint8)
    exact = exact.reshape(-1, 3)
    if not samples or len(exact) + frequent >= PALETTE_SIZE:
        raise ValueError(f"a shared palette needs samples and < {PALETTE_SIZE} fixed colours")
    packed = np.concatenate([_packed_image(im).reshape(-1) for im in samples])
    table = np.concatenate([exact, _most_frequent(packed, frequent, _packed(exact))])
    free = PALETTE_SIZE - len(table)
    every_fourth = _unpacked(packed[::4])[None]
    adaptive = Image.fromarray(every_fourth).quantize(free, method=Image.Quantize.MEDIANCUT)
    rest = np.asarray(adaptive.getpalette() or [], dtype=np.uint8)[: 3 * free].reshape(-1, 3)
    table = np.concatenate([table, rest])
    pad = np.repeat(table[:1], PALETTE_SIZE - len(table), axis=0)  # unused: the first colour
    return np.concatenate([table, pad])


def _packed(rgb: np.ndarray) -> np.ndarray:
    """RGB colours (..., 3) as one integer each: red | green << 8 | blue << 16."""
    rgb = np.asarray(rgb, dtype=np.uint32)
    return rgb[..., 0] | (rgb[..., 1] << 8) | (rgb[..., 2] << 16)


def _packed_image(img: Image.Image) -> np.ndarray:
    """(H, W) `_packed` colours of an image, read straight from its RGBA bytes."""
    rgba = np.frombuffer(img.convert("RGBA").tobytes(), dtype="<u4")
    return (rgba & 0xFFFFFF).reshape(img.height, img.width)


def _unpacked(colours: np.ndarray) -> np.ndarray:
    return np.stack([(colours >> s) & 255 for s in (0, 8, 16)], axis=-1).astype(np.uint8)


class PaletteMapper:
    """Maps RGB frames onto one palette, each colour to its nearest entry."""

    def __init__(self, palette: np.ndarray):
        self.palette = np.asarray(palette, dtype=np.uint8).reshape(PALETTE_SIZE, 3)
        self._index = np.zeros(1 << 24, dtype=np.uint8)
        self._known = np.zeros(1 << 24, dtype=bool)
        self._flat = [int(v) for v in self.palette.reshape(-1)]

    def _learn(self, colours: np.ndarray) -> None:
        """Nearest entries of the packed ``colours`` not seen before."""
        rgb = _unpacked(colours).astype(np.int32)
        entries = self.palette.astype(np.int32)
        for start in range(0, len(rgb), 4096):  # bounded memory: 4096 x 256 distances
            block = rgb[start : start + 4096]
            d = ((block[:, None, :] - entries[None]) ** 2).sum(axis=-1)
            self._index[colours[start : start + 4096]] = np.argmin(d, axis=1)
        self._known[colours] = True

    def __call__(self, frame: Image.Image) -> Image.Image:
        """The frame as a "P" image on the palette."""
        packed = _packed_image(frame)
        new = ~self._known[packed]
        if new.any():
            self._learn(np.unique(packed[new]))
        out = Image.fromarray(self._index[packed])  # "L"; putpalette makes it "P" as it is
        out.putpalette(self._flat)
        return out


def on_palette(frames: Iterable[Image.Image], palette: np.ndarray) -> Iterator[Image.Image]:
    """Each RGB frame mapped to the nearest colours of ``palette`` (no dithering)."""
    mapper = PaletteMapper(palette)
    return (mapper(frame) for frame in frames)
