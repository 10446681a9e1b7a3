"""Image files and grids: PNG (8/16-bit), JPEG, TIFF and float EXR writing, robust reading, contact sheets.

Lives at the bottom of the layer stack (numpy + Pillow; OpenEXR when installed) so that datasets,
training and reports can all write pictures. Every write is atomic and goes through
`atomic_path`, which records the file in the open output folder it lies in (`output_folder`).
"""

from __future__ import annotations

import contextlib
import os
import struct
import zlib
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np
from PIL import Image, ImageOps, UnidentifiedImageError

from . import output_folder
from .errors import DiffproxyError, ImageError


def ensure_writable_dir(path: str | os.PathLike) -> Path:
    """Create `path` (and parents) or raise a clear error if it cannot be written."""
    p = Path(path)
    try:
        output_folder.before_mkdir(p)
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise DiffproxyError(f"cannot create output folder '{p}': {e.strerror}") from None
    if not os.access(p, os.W_OK):
        raise DiffproxyError(f"output folder '{p}' is not writable")
    return p


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[str]:
    """A temporary file name beside `path` to write to; renamed into place when the block ends
    without error (removed otherwise), so readers never see half a file.

    Inside an open output folder the file is recorded first, and one the project did not write is
    refused (`output_folder`)."""
    path = Path(path)
    if path.is_dir():
        raise DiffproxyError(f"output '{path}' is a folder; a file name is expected here")
    ensure_writable_dir(path.parent)
    output_folder.before_write(path)
    with output_folder.atomic_path(path) as tmp:
        yield tmp


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write `data` to `path` atomically (see `atomic_path`)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(data)


_ROWS_PER_BAND = 64


def to_uint(img: np.ndarray, bits: int = 8) -> np.ndarray:
    """[0, 1] floats → uint8 or uint16 with rounding (NaN → 0), a band of rows at a time so that a
    large map needs no full-size float64 temporaries and Ctrl-C is seen between bands."""
    img = np.atleast_1d(np.asarray(img))
    top = (1 << bits) - 1
    out = np.empty(img.shape, np.uint8 if bits == 8 else np.uint16)
    for y in range(0, img.shape[0], _ROWS_PER_BAND):
        band = np.nan_to_num(np.asarray(img[y:y + _ROWS_PER_BAND], dtype=np.float64), nan=0.0)
        out[y:y + _ROWS_PER_BAND] = np.rint(np.clip(band, 0.0, 1.0) * top)
    return out


def _hwc(img: np.ndarray) -> np.ndarray:
    """(H, W) or (H, W, 3) from (H, W), (H, W, 1), (1|3, H, W) or (H, W, 3)."""
    img = np.asarray(img)
    if img.ndim == 3 and img.shape[0] in (1, 3) and img.shape[-1] not in (1, 3):
        img = np.moveaxis(img, 0, -1)
    if img.ndim == 3 and img.shape[-1] == 1:
        img = img[..., 0]
    return img


def encode_png(img: np.ndarray, bits: int = 8) -> bytes:
    """PNG bytes of a [0, 1] gray (H, W) or RGB (H, W, 3) float image, 8 or 16 bits per channel."""
    img = _hwc(img)
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[-1] != 3):
        raise ImageError(f"PNG export needs a gray or RGB image, got shape {img.shape}")
    if bits == 16:
        return _encode_png16(img)
    import io

    buf = io.BytesIO()
    Image.fromarray(to_uint(img, 8)).save(buf, format="PNG")
    return buf.getvalue()


def _encode_png16(img: np.ndarray) -> bytes:
    """A 16-bit gray or RGB PNG (Pillow writes 16-bit gray only), compressed a band of rows at a
    time so that memory stays small and Ctrl-C is seen between bands."""
    h, w = img.shape[:2]
    colour_type = 0 if img.ndim == 2 else 2

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    z = zlib.compressobj(6)
    idat = []
    for y in range(0, h, _ROWS_PER_BAND):
        band = to_uint(img[y:y + _ROWS_PER_BAND], 16).astype(">u2").reshape(-1, w * (1 if img.ndim == 2 else 3))
        rows = np.concatenate([np.zeros((len(band), 1), np.uint8), band.view(np.uint8)], axis=1)  # filter 0
        idat.append(z.compress(rows.tobytes()))
    idat.append(z.flush())
    header = struct.pack(">IIBBBBB", w, h, 16, colour_type, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", b"".join(idat)) + chunk(b"IEND", b"")


FORMATS = {".png": "PNG", ".jpg": "JPEG", ".jpeg": "JPEG", ".tif": "TIFF", ".tiff": "TIFF"}
"""Image file formats by extension (`save_image`); JPEG holds 8 bits per channel only. EXR has its
own writer, `save_exr` (float32, unclipped)."""


def save_png(path: str | os.PathLike, img: np.ndarray, bits: int = 8) -> Path:
    """Save a [0, 1] gray (H, W) or RGB (H, W, 3) float image as an 8- or 16-bit PNG, atomically."""
    if Path(path).suffix.lower() != ".png":
        raise ImageError(f"output '{path}' must end in .png")
    atomic_write_bytes(path, encode_png(img, bits))
    return Path(path)


def save_image(path: str | os.PathLike, img: np.ndarray, bits: int = 8) -> Path:
    """Save a [0, 1] float image in the format its extension names (`FORMATS`), atomically.

    `bits` 16 applies to PNG (gray or RGB) and TIFF (gray only); a JPEG is always 8-bit. Another
    extension is an `ImageError`, so a file never holds bytes of a format its name does not say.
    """
    import io

    if Path(path).is_dir():
        raise ImageError(f"output '{path}' is a folder; a file name is expected here")
    fmt = FORMATS.get(Path(path).suffix.lower())
    if fmt is None:
        raise ImageError(f"output '{path}': unknown image extension '{Path(path).suffix}' "
                         f"(use {', '.join(FORMATS)})")
    if fmt == "PNG":
        return save_png(path, img, bits)
    img = _hwc(img)
    if fmt == "TIFF" and bits == 16:
        if img.ndim != 2:
            raise ImageError("16-bit TIFF export supports grayscale images only (use .png for 16-bit RGB)")
        pil = Image.fromarray(to_uint(img, 16))
    else:
        pil = Image.fromarray(to_uint(img, 8))
    buf = io.BytesIO()
    pil.save(buf, format=fmt, **({"quality": 95} if fmt == "JPEG" else {}))
    atomic_write_bytes(path, buf.getvalue())
    return Path(path)


def save_exr(path: str | os.PathLike, img: np.ndarray) -> Path:
    """Save a gray (H, W) or RGB (H, W, 3) image as float32 EXR (values kept as they are, not
    clipped), atomically; needs the optional OpenEXR package."""
    exr = require_openexr()
    img = np.ascontiguousarray(_hwc(img), dtype=np.float32)
    channels = {"Y" if img.ndim == 2 else "RGB": img}
    with atomic_path(path) as tmp, exr.File({"compression": exr.ZIP_COMPRESSION, "type": exr.scanlineimage},
                                             channels) as f:
        f.write(tmp)
    return Path(path)


def load_exr(path: str | os.PathLike) -> np.ndarray:
    """A float32 EXR written by `save_exr`: (H, W) for a Y channel, (H, W, 3) for RGB."""
    exr = require_openexr()
    try:
        with exr.File(str(path)) as f:          # the channels' pixels live only while the file is open
            channels = {name: np.array(c.pixels, dtype=np.float32) for name, c in f.channels().items()}
    except Exception as e:  # OpenEXR raises bare Exception/RuntimeError for unreadable files
        raise ImageError(f"cannot read EXR '{path}': {e}") from None
    for name in ("RGB", "Y"):
        if name in channels:
            return channels[name]
    raise ImageError(f"EXR '{path}' has neither an RGB nor a Y channel (has {', '.join(channels)})")


def require_openexr():
    try:
        import OpenEXR
    except ImportError:
        raise ImageError("EXR output needs the OpenEXR package: pip install 'diffproxy[export]'") from None
    return OpenEXR


def load_image(path: str | os.PathLike, mode: str = "RGB") -> np.ndarray:
    """Read an image as float32 in [0, 1]: (H, W, 3) for mode "RGB", (H, W) for "L".

    Handles 8/16-bit, gray, RGBA (alpha dropped onto black) and palette images, and applies the
    EXIF orientation (a phone photo is read upright); corrupt, unreadable or decompression-bomb
    files raise an `ImageError` naming the file.
    """
    p = Path(path)
    if not p.is_file():
        raise ImageError(f"image '{p}' does not exist")
    try:
        with Image.open(p) as im:
            im.load()
            arr = _pil_to_float(ImageOps.exif_transpose(im), mode)
    except Image.DecompressionBombError as e:
        raise ImageError(f"image '{p}' is too large to decode safely ({e})") from None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as e:
        raise ImageError(f"cannot read image '{p}': {e}") from None
    if min(arr.shape[:2]) < 1:
        raise ImageError(f"image '{p}' is empty")
    return arr


def _pil_to_float(im: Image.Image, mode: str) -> np.ndarray:
    if im.mode in ("I;16", "I;16B", "I;16L", "I"):
        a = np.asarray(im, dtype=np.float64)
        a = a / (65535.0 if a.max() > 255 or im.mode.startswith("I;16") else 255.0)
        gray = np.clip(a, 0, 1).astype(np.float32)
        return gray if mode == "L" else np.repeat(gray[..., None], 3, axis=2)
    if im.mode in ("RGBA", "LA", "PA") or (im.mode == "P" and "transparency" in im.info):
        im = im.convert("RGBA")
        a = np.asarray(im, dtype=np.float32) / 255.0
        rgb = a[..., :3] * a[..., 3:4]
    else:
        rgb = np.asarray(im.convert("RGB"), dtype=np.float32) / 255.0
    if mode == "L":
        return (rgb @ np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)).astype(np.float32)
    return rgb


def centre_square(img: np.ndarray, what: str, notices: list[str]) -> np.ndarray:
    """The largest centred square of an (H, W[, C]) image; a notice naming `what` when it crops."""
    h, w = img.shape[:2]
    if h == w:
        return img
    s = min(h, w)
    y, x = (h - s) // 2, (w - s) // 2
    notices.append(f"{what} was {w}×{h}: centre-cropped to {s}×{s}")
    return img[y:y + s, x:x + s]


def grid(images: Sequence[np.ndarray], cols: int | None = None, pad: int = 2, fill: float = 1.0) -> np.ndarray:
    """Lay equally sized gray or RGB images out in a grid (a contact sheet) with `pad` px borders."""
    if not len(images):
        raise ImageError("cannot make a grid of zero images")
    ims = [np.asarray(i, dtype=np.float32) for i in images]
    ims = [np.repeat(i[..., None], 3, axis=2) if i.ndim == 2 else i for i in ims]
    h, w = ims[0].shape[:2]
    cols = cols or int(np.ceil(np.sqrt(len(ims))))
    rows = int(np.ceil(len(ims) / cols))
    sheet = np.full((rows * (h + pad) + pad, cols * (w + pad) + pad, 3), fill, np.float32)
    for k, im in enumerate(ims):
        r, c = divmod(k, cols)
        y, x = pad + r * (h + pad), pad + c * (w + pad)
        sheet[y:y + h, x:x + w] = im
    return sheet


def tile(img: np.ndarray, k: int = 2) -> np.ndarray:
    """Repeat an image k×k times (shows tileability)."""
    reps = (k, k) + (1,) * (np.asarray(img).ndim - 2)
    return np.tile(img, reps)
