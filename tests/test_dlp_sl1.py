"""SL1 and PNG-zip export: archive layout, config.ini keys and statistics, image size."""

from __future__ import annotations

import io
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lipro_dlp.raster import orient
from lipro_dlp.settings import SCHEMA
from lipro_dlp.sl1 import PngZipSink, Sl1Sink, Spool, encode_png, prusa_display
from lipro_dlp.technology import DlpTechnology
from PIL import Image

from lipro_core.errors import LiproError
from lipro_core.section import ExPolygon, Section

PROFILES = Path(__file__).resolve().parents[1] / "lipro_core" / "profiles"


def sl1_settings(**overrides):
    profile = tomllib.loads((PROFILES / "prusa-sl1.toml").read_text())["settings"]
    return SCHEMA.resolve(("prusa-sl1.toml", profile), ("test", overrides))


def layers(s, n=3):
    """n LayerPlans of a shrinking square near the plate's centre."""
    sections = [
        Section(
            0.025 + 0.05 * k,
            k,
            (ExPolygon(np.array([[50, 30], [60 - k, 30], [60 - k, 40], [50, 40]], float)),),
            (0,),
        )
        for k in range(n)
    ]
    return list(DlpTechnology().plan_sections(sections, s))


def ini(text):
    return dict(line.split(" = ", 1) for line in text.splitlines())


def run_sink(cls, path, s, plans):
    sink = cls(str(path), DlpTechnology(), s, None)
    sink.open([])
    for plan in plans:
        sink.write(plan)
    return sink.close([])


def test_sl1_archive_has_the_layout_prusa_printers_read(tmp_path):
    s = sl1_settings(antialias=1, area_fill=0.5)
    plans = layers(s, 3)
    path = tmp_path / "my part.sl1"
    summary = run_sink(Sl1Sink, path, s, plans)
    with zipfile.ZipFile(path) as z:
        assert z.testzip() is None
        names = z.namelist()
        assert sorted(names) == [
            "config.ini",
            "my_part00000.png",
            "my_part00001.png",
            "my_part00002.png",
            "prusaslicer.ini",
        ]
        config = ini(z.read("config.ini").decode())
        slicer = ini(z.read("prusaslicer.ini").decode())
        pngs = [Image.open(io.BytesIO(z.read(f"my_part{k:05d}.png"))) for k in range(3)]
    assert config["action"] == "print" and config["jobDir"] == "my_part"
    assert float(config["expTime"]) == 6.0 and float(config["expTimeFirst"]) == 35.0
    assert config["numFade"] == "10" and float(config["layerHeight"]) == 0.05
    assert config["printerModel"] == "SL1" and config["printProfile"] == "0.05 Normal"
    assert config["materialName"] == "Prusa Orange Tough 0.05"
    assert float(config["usedMaterial"]) == pytest.approx(
        sum(p.material for p in plans) / 1000, abs=1e-6
    )
    assert float(config["printTime"]) == pytest.approx(sum(p.time for p in plans), abs=0.06)
    # the ~10 x 10 mm squares light about 1 % of the 120.96 x 68.04 mm display: over 0.5 %
    assert (config["numSlow"], config["numFast"]) == ("3", "0")
    assert slicer["display_orientation"] == "portrait"
    assert (slicer["display_mirror_x"], slicer["display_mirror_y"]) == ("1", "0")
    assert (slicer["display_pixels_x"], slicer["display_pixels_y"]) == ("2560", "1440")
    assert float(slicer["display_width"]) == pytest.approx(120.96)
    assert float(slicer["display_height"]) == pytest.approx(68.04)
    for png, plan in zip(pngs, plans, strict=True):
        assert png.mode == "L" and png.size == (1440, 2560)
        np.testing.assert_array_equal(np.asarray(png), plan.image)
    assert summary["layers"] == 3


def test_numslow_counts_layers_over_area_fill(tmp_path):
    s = sl1_settings(antialias=1, area_fill=50.0)
    path = tmp_path / "a.sl1"
    run_sink(Sl1Sink, path, s, layers(s, 2))
    with zipfile.ZipFile(path) as z:
        config = ini(z.read("config.ini").decode())
    assert (config["numSlow"], config["numFast"]) == ("0", "2")


def test_png_encoder_round_trips_through_pillow():
    image = np.random.default_rng(3).integers(0, 256, (37, 91), dtype=np.uint8)
    png = Image.open(io.BytesIO(encode_png(image)))
    assert png.format == "PNG" and png.mode == "L" and png.size == (91, 37)
    np.testing.assert_array_equal(np.asarray(png), image)


def test_pngzip_is_a_plain_png_stack(tmp_path):
    s = SCHEMA.resolve(("test", {"resolution_x": 1280, "resolution_y": 800, "pixel_size": 0.1}))
    plans = layers(s, 2)
    path = tmp_path / "stack.zip"
    run_sink(PngZipSink, path, s, plans)
    with zipfile.ZipFile(path) as z:
        assert z.namelist() == ["stack00000.png", "stack00001.png"]
        img = np.asarray(Image.open(io.BytesIO(z.read("stack00001.png"))))
    np.testing.assert_array_equal(img, plans[1].image)
    assert img.shape == (800, 1280)


def test_abort_removes_the_unfinished_archive(tmp_path):
    s = SCHEMA.resolve(("test", {"resolution_x": 320, "resolution_y": 200}))
    path = tmp_path / "gone.sl1"
    sink = Sl1Sink(str(path), DlpTechnology(), s, None)
    sink.open([])
    sink.write(layers(s, 1)[0])
    sink.abort("test")
    assert not path.exists()


@pytest.mark.parametrize("limit", [0, 50, 1 << 20])
def test_spooled_archive_has_the_bytes_of_a_zip_written_to_disk(tmp_path, limit):
    members = [(f"m{k}.png", bytes(range(k, 40 + 7 * k))) for k in range(6)]
    members.append(("config.ini", b"a = 1\n" * 40))

    def fill(archive, drain=lambda: None):
        for name, data in members:
            info = zipfile.ZipInfo(name, (2026, 12, 17, 22, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED if name.endswith("ini") else 0
            archive.writestr(info, data)
            drain()

    with zipfile.ZipFile(tmp_path / "disk.zip", "w") as archive:
        fill(archive)
    with open(tmp_path / "spool.zip", "wb") as file:
        spool = Spool(file)
        with zipfile.ZipFile(spool, "w") as archive:
            fill(archive, lambda: spool.drain(limit))
        assert len(spool.buf) > 0  # the end records: held until the last drain
        spool.drain()
    assert (tmp_path / "spool.zip").read_bytes() == (tmp_path / "disk.zip").read_bytes()
    if limit == 0:  # drained after every member: a seek back before them is refused
        with pytest.raises(OSError, match="cannot seek to 0"):
            spool.seek(0)


def test_unwritable_target_is_one_clear_error(tmp_path):
    s = SCHEMA.resolve(("test", {}))
    sink = Sl1Sink(str(tmp_path / "missing" / "x.sl1"), DlpTechnology(), s, None)
    with pytest.raises(LiproError, match="cannot write .*x.sl1"):
        sink.open([])


def test_every_rotate_mirror_has_one_distinct_prusaslicer_equivalent():
    seen = {}
    for rotate in (0, 90, 180, 270):
        for mx in (False, True):
            for my in (False, True):
                image = orient(np.arange(6).reshape(2, 3), rotate, mx, my).tobytes()
                seen.setdefault(image, set()).add(prusa_display(rotate, mx, my))
    assert len(seen) == 8 and all(len(v) == 1 for v in seen.values())
    assert prusa_display(0, False, False) == ("landscape", False, False)
    assert prusa_display(90, False, True) == ("portrait", True, False)
