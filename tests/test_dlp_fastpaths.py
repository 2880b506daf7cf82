"""The fast paths of the dlp plugin give the same pixels as the plain algorithms."""

import io
import zlib

import numpy as np
import pytest
from lipro_dlp.pipeline import lit_rows, lit_span
from lipro_dlp.raster import Rasterizer
from lipro_dlp.sl1 import _adler_zeros, _zeros, encode_png
from PIL import Image

from lipro_core.raster import _touched, coverage_runs, crossings, expand, run_total, winding_block


def dense_winding(u0, v0, u1, v1, rows, cols):
    """The plain scan conversion: ±1 per crossing, running sum along each row."""
    i, x, d = crossings(u0, v0, u1, v1, rows)
    j = np.clip(np.ceil(x - 0.5), 0, cols).astype(np.int64)
    acc = np.zeros((rows, cols + 1), np.int64)
    np.add.at(acc, (i, j), d)
    return np.cumsum(acc, axis=1)[:, :-1] != 0


def edges_of(rings):
    e = np.concatenate([np.hstack([r, np.roll(r, -1, axis=0)]) for r in rings])
    return e[:, 0], e[:, 1], e[:, 2], e[:, 3]


@pytest.mark.parametrize("seed", range(8))
def test_run_length_winding_equals_the_dense_running_sum(seed):
    rng = np.random.default_rng(seed)
    rows, cols = 37, 53
    rings = []
    for _ in range(int(rng.integers(1, 6))):
        n = int(rng.integers(3, 12))  # random, self-crossing, partly off the grid
        rings.append(rng.uniform(-5, 60, (n, 2)))
    rings.append(np.array([[10.5, 10.5], [20.5, 10.5], [20.5, 20.5], [10.5, 20.5]]))  # on centres
    u0, v0, u1, v1 = edges_of(rings)
    want = dense_winding(u0, v0, u1, v1, rows, cols)
    found = winding_block(u0, v0, u1, v1, rows, cols)
    got = np.zeros((rows, cols), bool)
    if found is not None:
        r0, c0, mask = found
        got[r0 : r0 + mask.shape[0], c0 : c0 + mask.shape[1]] = mask
    np.testing.assert_array_equal(got, want)


def dense_coverage(u0, v0, u1, v1, rows, cols, samples):
    """The plain anti-aliased scan conversion over the crossings' bounding block:
    a float32 accumulator summed along each row. Returns (r0, c0, coverage)."""
    i, x, d = crossings(u0, v0, u1, v1, rows * samples)
    i //= samples
    x = np.clip(x, 0.0, cols)
    m = np.minimum(np.floor(x), cols - 1).astype(np.int64)
    frac = (x - m).astype(np.float32)
    w = d.astype(np.float32) / np.float32(samples)
    r0, c0 = int(i.min()), int(m.min())
    acc = np.zeros((int(i.max()) + 1 - r0, int(m.max()) + 2 - c0), np.float32)
    np.add.at(acc, (i - r0, m - c0), w * (1.0 - frac))
    np.add.at(acc, (i - r0, m + 1 - c0), w * frac)
    np.cumsum(acc, axis=1, out=acc)
    return r0, c0, np.minimum(np.abs(acc[:, :-1]), 1.0)


def coverage_block(u0, v0, u1, v1, rows, cols, samples):
    """(r0, c0, coverage 0..1) of the runs."""
    r0, c0, shape, starts, values = coverage_runs(u0, v0, u1, v1, rows, cols, samples)
    return r0, c0, np.minimum(np.abs(expand(starts, values, shape)), 1.0)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("samples", [2, 4, 8])
def test_run_length_coverage_is_bit_identical_to_the_dense_sum(seed, samples):
    rng = np.random.default_rng(seed)
    rows, cols = 29, 41
    rings = [rng.uniform(-3, 45, (int(rng.integers(3, 9)), 2)) for _ in range(3)]
    u0, v0, u1, v1 = edges_of(rings)
    r0, c0, want = dense_coverage(u0, v0 * samples, u1, v1 * samples, rows, cols, samples)
    got = coverage_block(u0, v0 * samples, u1, v1 * samples, rows, cols, samples)
    assert got[:2] == (r0, c0)
    np.testing.assert_array_equal(got[2], want)  # exactly, not approximately
    assert want.max() > 0


@pytest.mark.parametrize("seed", range(6))
def test_touched_pixels_are_numpys_unique_of_both_shares(seed):
    rng = np.random.default_rng(seed)
    at = rng.integers(0, 40, int(rng.integers(1, 60)))  # repeats and neighbours
    want, inverse = np.unique(np.concatenate([at, at + 1]), return_inverse=True)
    got, index = _touched(at)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(index, inverse[: len(at)])
    np.testing.assert_array_equal(index + 1, inverse[len(at) :])


def test_run_total_is_the_sum_of_the_block_without_the_spare_column():
    # rows of 4 (3 + the spare one): [3, 3, 5 | 5] and [0, 0, 0 | 9]
    starts, values = np.array([0, 2, 4, 7]), np.array([3, 5, 0, 9], np.uint8)
    np.testing.assert_array_equal(expand(starts, values, (2, 4)), [[3, 3, 5], [0, 0, 0]])
    assert run_total(starts, values, (2, 4)) == 11


@pytest.mark.parametrize("seed", range(6))
def test_run_total_of_coverage_runs_is_the_block_sum(seed):
    rng = np.random.default_rng(seed)
    rows, cols, samples = 29, 41, 4
    rings = [rng.uniform(-3, 45, (int(rng.integers(3, 9)), 2)) for _ in range(3)]
    u0, v0, u1, v1 = edges_of(rings)
    r0, c0, shape, starts, values = coverage_runs(u0, v0 * 4, u1, v1 * 4, rows, cols, samples)
    cover = np.minimum(np.abs(values), np.float32(1))
    grey = (cover * np.float32(255) + np.float32(0.5)).astype(np.uint8)
    assert run_total(starts, grey, shape) == int(expand(starts, grey, shape).sum()) > 0


@pytest.mark.parametrize("sets", [["antialias=4"], ["antialias=4", "gamma=1.7"], ["antialias=1"]])
def test_block_lit_is_the_image_sum(sets):
    from lipro_dlp.technology import DlpTechnology

    from lipro_core import profiles
    from lipro_core.section import Section

    s = profiles.resolve(DlpTechnology(), "generic-dlp", sets)
    ras = Rasterizer(s)
    w = ras.width * ras.pixel_size
    t = np.linspace(0, 2 * np.pi, 41)[:-1]
    disc = np.c_[3 + 1.3 * np.cos(t), 2 + 1.3 * np.sin(3 * t) * 0.5 + 0.4 * np.sin(t)]
    edge = np.array([[w - 1.03, 1.0], [w + 2.0, 1.0], [w + 2.0, 2.52], [w - 1.03, 2.52]])
    image, lit = ras.render(Section.from_rings([disc, edge], 0.0))
    want = float(np.count_nonzero(image)) if sets == ["antialias=1"] else image.sum() / 255.0
    assert lit == want and type(lit) is type(want) and lit > 0
    assert image[:, -1].any()  # the part runs off the image's right edge


def test_lit_rows_and_span():
    image = np.zeros((7, 13), np.uint8)
    assert len(lit_rows(image)) == 0 and lit_span(image) == slice(0, 0)
    image[2, 12], image[5, 0] = 1, 255
    assert list(lit_rows(image)) == [2, 5] and lit_span(image) == slice(2, 6)
    assert list(lit_rows(image[:, ::-1])) == [2, 5]  # a view that is not contiguous


def test_antialiased_image_is_the_grey_of_the_dense_coverage():
    from lipro_dlp.technology import DlpTechnology

    from lipro_core import profiles
    from lipro_core.section import Section

    s = profiles.resolve(DlpTechnology(), "generic-dlp", ["antialias=4", "gamma=1.7"])
    ras = Rasterizer(s)
    t = np.linspace(0, 2 * np.pi, 41)[:-1]
    disc = np.c_[3 + 1.3 * np.cos(t), 2 + 1.3 * np.sin(3 * t) * 0.5 + 0.4 * np.sin(t)]
    image = ras(Section.from_rings([disc], 0.0))
    u0, v0, u1, v1 = ras.to_pixels(np.column_stack(edges_of([disc])))
    r0, c0, cover = dense_coverage(u0, v0 * 4, u1, v1 * 4, *ras.shape, 4)
    grey = np.zeros(ras.shape, np.uint8)
    block = (cover * np.float32(255.0) + np.float32(0.5)).astype(np.uint8)
    grey[r0 : r0 + block.shape[0], c0 : c0 + block.shape[1]] = block
    np.testing.assert_array_equal(image, np.take(ras.lut, grey))
    assert np.count_nonzero((image > 0) & (image < 255)) > 0


def decode(png: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(png)))


@pytest.mark.parametrize(
    "rows",
    [[], [0], [36], [0, 36], [5, 6, 7, 30], list(range(37))],
    ids=["black", "first", "last", "first+last", "middle", "all"],
)
def test_png_with_black_rows_spliced_in_decodes_to_the_image(rows):
    rng = np.random.default_rng(1)
    image = np.zeros((37, 91), np.uint8)
    image[rows] = rng.integers(0, 256, (len(rows), 91))
    png = encode_png(image)
    np.testing.assert_array_equal(decode(png), image)
    idat = png[png.index(b"IDAT") + 4 : png.index(b"IEND") - 8]
    raw = zlib.decompress(idat)  # checks the Adler-32 of the spliced stream too
    assert raw == np.hstack([np.zeros((37, 1), np.uint8), image]).tobytes()


def test_zero_pieces_and_adler_of_zero_runs():
    for n in (0, 1, 2, 3, 1000, 65536, 123457):
        body = _zeros(n) + zlib.compressobj(1, zlib.DEFLATED, -15).flush(zlib.Z_FINISH)
        assert zlib.decompress(body, -15) == bytes(n)
        assert _adler_zeros(zlib.adler32(b"abc"), n) == zlib.adler32(bytes(n), zlib.adler32(b"abc"))


def test_large_layer_png_is_small_and_exact():
    image = np.zeros((2560, 1440), np.uint8)
    yy, xx = np.mgrid[:2560, :1440]
    image[(yy - 1300) ** 2 + (xx - 700) ** 2 < 400**2] = 255
    png = encode_png(image)
    assert len(png) < 40_000
    np.testing.assert_array_equal(decode(png), image)
