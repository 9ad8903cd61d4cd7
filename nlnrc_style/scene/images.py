"""Images as linear RGB: EXR as stored, Radiance HDR (RGBE), 8-bit images (PNG, JPEG) decoded from
sRGB unless ``raw`` (Mitsuba's convention for bitmaps). Used by environment maps and by the XML
reader's stand-ins for textures."""

from __future__ import annotations

import numpy as np


def srgb_to_linear(y: np.ndarray) -> np.ndarray:
    """The sRGB transfer function inverted, elementwise, for values in [0, 1]."""
    return np.where(y <= 0.04045, y / 12.92, ((y + 0.055) / 1.055) ** 2.4)


def read_image_linear(path: str, raw: bool = False) -> np.ndarray:
    """An image file as float64 (H, W, 3) linear RGB (raises on unreadable files)."""
    low = path.lower()
    if low.endswith(".exr"):
        from ..outputs import read_exr_rgb

        return read_exr_rgb(path).astype(np.float64)
    if low.endswith(".hdr") or low.endswith(".pic"):
        return read_rgbe(path)
    from PIL import Image

    with Image.open(path) as im:
        img = np.asarray(im.convert("RGB"), np.float64) / 255.0
    return img if raw else srgb_to_linear(img)


def read_rgbe(path: str) -> np.ndarray:
    """A Radiance HDR (RGBE) image as linear RGB (H, W, 3) float64: the header, a '-Y H +X W'
    resolution line, then flat or run-length-encoded scanlines."""
    with open(path, "rb") as f:
        data = f.read()
    pos = 0
    header = []
    while True:
        end = data.index(b"\n", pos)
        line = data[pos:end].decode("ascii", "replace").strip()
        pos = end + 1
        if not line:
            break
        header.append(line)
    if not header or not header[0].startswith("#?"):
        raise ValueError("not a Radiance HDR file")
    if any(h.startswith("FORMAT=") and h != "FORMAT=32-bit_rle_rgbe" for h in header):
        raise ValueError("only the 32-bit_rle_rgbe format is read")
    end = data.index(b"\n", pos)
    res = data[pos:end].decode("ascii").split()
    pos = end + 1
    if len(res) != 4 or res[0] != "-Y" or res[2] != "+X":
        raise ValueError(f"unsupported orientation {' '.join(res)!r} (only -Y H +X W)")
    h, w = int(res[1]), int(res[3])
    buf = np.frombuffer(data, np.uint8, offset=pos)
    out = np.empty((h, w, 4), np.uint8)
    i = 0
    for y in range(h):
        if 8 <= w < 32768 and buf[i] == 2 and buf[i + 1] == 2 and (int(buf[i + 2]) << 8 | int(buf[i + 3])) == w:
            i += 4
            for c in range(4):
                x = 0
                while x < w:
                    n = int(buf[i])
                    i += 1
                    if n > 128:
                        out[y, x:x + n - 128, c] = buf[i]
                        i += 1
                        x += n - 128
                    else:
                        out[y, x:x + n, c] = buf[i:i + n]
                        i += n
                        x += n
        else:
            out[y] = buf[i:i + 4 * w].reshape(w, 4)
            i += 4 * w
    e = out[..., 3].astype(np.int32)
    scale = np.where(e > 0, np.ldexp(1.0, e - 136), 0.0)
    return out[..., :3].astype(np.float64) * scale[..., None]
