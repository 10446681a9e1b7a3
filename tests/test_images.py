"""Image files: EXIF orientation on load, output format from the extension."""

import numpy as np
import pytest
from PIL import Image

from diffproxy.errors import ImageError
from diffproxy.images import load_image, save_image, save_png

ORIENTATION = 0x0112


def test_exif_orientation_is_applied_on_load(tmp_path):
    pixels = np.zeros((20, 40, 3), np.uint8)          # stored landscape, left half white
    pixels[:, :20] = 255
    path = tmp_path / "phone.jpg"
    exif = Image.Exif()
    exif[ORIENTATION] = 6                              # "rotate 90° clockwise to view"
    Image.fromarray(pixels).save(path, exif=exif, quality=100)
    upright = load_image(path)
    assert upright.shape == (40, 20, 3)                # portrait, as the phone showed it
    assert upright[:20].mean() > 0.9 and upright[20:].mean() < 0.1   # the white half is now on top
    plain = tmp_path / "plain.jpg"
    Image.fromarray(pixels).save(plain, quality=100)
    assert load_image(plain).shape == (20, 40, 3)


@pytest.mark.parametrize("name, fmt, mode", [("x.png", "PNG", "I;16"), ("x.tif", "TIFF", "I;16"),
                                             ("x.jpg", "JPEG", "L"), ("x.JPEG", "JPEG", "L")])
def test_the_format_follows_the_extension(tmp_path, name, fmt, mode):
    save_image(tmp_path / name, np.linspace(0, 1, 64).reshape(8, 8), bits=16)
    with Image.open(tmp_path / name) as im:
        assert im.format == fmt and im.mode == mode


def test_an_unknown_extension_is_refused_and_writes_nothing(tmp_path):
    with pytest.raises(ImageError, match="unknown image extension '.bmp'"):
        save_image(tmp_path / "x.bmp", np.zeros((8, 8)))
    with pytest.raises(ImageError, match="must end in .png"):
        save_png(tmp_path / "x.jpg", np.zeros((8, 8)))
    assert not list(tmp_path.iterdir())
