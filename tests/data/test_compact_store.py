"""Hand crops stored as JPEG / PNG inside the features HDF5: exact, bounded, bit-stable, streaming, small."""

import tracemalloc

import h5py
import numpy as np
import pytest

from stadnet_keras.data.crops_codec import (
    CropView, check_encoding, crop_dataset, crop_encoding, decode_crop, encode_crop, parse_crop_dtype,
)
from stadnet_keras.data.hdf5 import SampleFile, SampleFileWriter, base_attributes, features_schema, read_all
from stadnet_keras.data.isogd import load_isogd
from stadnet_keras.data.merge import merge_files
from stadnet_keras.config import PreparationConfig
from stadnet_keras.data.prepare import prepare_dataset
from tests.data.helpers import BodyScaledDepth

SIZE = 75
#: JPEG quality of these tests and the bound it must keep on the synthetic crops (measured: 38.6 dB at 75 px)
QUALITY, MIN_PSNR = 90, 35.0


class Interrupted(Exception):
    pass


def _prepare(synth_set, records, out, encoding, **options):
    config = PreparationConfig(crop_size=SIZE, pose_root=synth_set.root / "pose",
                               static_labels=synth_set.root / "static_labels", crop_encoding=encoding, jpeg_quality=QUALITY)
    return prepare_dataset(records, out, synth_set.class_names, config, depth_estimators=BodyScaledDepth(),
                           progress=False, **options)


def _stored(path, name="left"):
    """The stored bytes of every crop of ``name`` (row-major), as one list of bytes objects."""
    with h5py.File(path, "r") as handle:
        return [bytes(crop) for crop in handle[name][...].reshape(-1)]


@pytest.fixture(scope="module")
def prepared(synth_set, tmp_path_factory):
    """The first four videos prepared with lzf and jpeg (the jpeg run interrupted after one video, then resumed)."""
    folder = tmp_path_factory.mktemp("compact")
    records = load_isogd(synth_set.root)[:4]
    lzf = _prepare(synth_set, records, folder / "lzf.h5", "lzf")

    def stop(count):
        if count == 1:
            raise Interrupted()

    with pytest.raises(Interrupted):
        _prepare(synth_set, records, folder / "resumed.h5", "jpeg", on_video_done=stop)
    resumed = _prepare(synth_set, records, folder / "resumed.h5", "jpeg")
    assert (resumed.done, resumed.skipped) == (3, 1)
    jpeg = _prepare(synth_set, records, folder / "jpeg.h5", "jpeg")
    return {"records": records, "lzf": lzf.out, "jpeg": jpeg.out, "resumed": resumed.out, "folder": folder}


def test_codec_round_trips_and_bad_input():
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (SIZE, SIZE, 3), dtype=np.uint8)
    assert np.array_equal(decode_crop(encode_crop(image, "png"), image.shape), image)  # lossless
    smooth = np.zeros((SIZE, SIZE, 3), np.uint8)
    smooth[:, :, 0] = np.linspace(0, 255, SIZE).astype(np.uint8)[None]  # a red ramp: RGB order kept
    decoded = decode_crop(encode_crop(smooth, "jpeg", 95), smooth.shape)
    assert np.abs(decoded.astype(int) - smooth).max() <= 8 and decoded[..., 0].mean() > 4 * decoded[..., 2].mean() + 50
    zero = np.zeros_like(image)
    for encoding in ("png", "jpeg"):  # an absent hand: no bytes, zeros back (exact)
        assert encode_crop(zero, encoding).size == 0
    assert not decode_crop(np.zeros(0, np.uint8), image.shape).any()
    assert parse_crop_dtype("jpeg:90") == ("jpeg", 90) and parse_crop_dtype("u1") is None
    with pytest.raises(ValueError, match="Received: 101"):
        check_encoding("jpeg", 101)
    with pytest.raises(ValueError, match="Received: 'webp'"):
        check_encoding("webp")
    with pytest.raises(ValueError, match="prepare.crop_encoding.*Received: 'webp'"):
        PreparationConfig(crop_size=SIZE, crop_encoding="webp")


def test_png_exact_jpeg_bounded_and_smaller(prepared):
    lzf, jpeg = read_all(prepared["lzf"]), read_all(prepared["jpeg"])
    assert jpeg["left"].shape == lzf["left"].shape == (4, 40, SIZE, SIZE, 3)
    with h5py.File(prepared["jpeg"], "r") as handle:
        assert crop_encoding(handle) == ("jpeg", QUALITY)
        assert handle["left"].attrs["encoding"] == "jpeg" and handle["left"].attrs["quality"] == QUALITY
        assert handle["left"].shape == (4, 40)  # one JPEG per crop
    for name in ("pose", "hand_present", "length", "label", "static_left", "static_right"):
        assert np.array_equal(lzf[name], jpeg[name]), name
    for column, side in enumerate(("left", "right")):
        present = lzf["hand_present"][..., column].astype(bool)
        assert not jpeg[side][~present].any()  # absent hands and padding stay exactly zero
        error = (lzf[side][present].astype(np.float64) - jpeg[side][present]) ** 2
        psnr = 10 * np.log10(255.0**2 / error.mean())
        assert psnr >= MIN_PSNR, (side, psnr)
    # PNG: the same crops written through the schema's writer come back exactly
    path = prepared["folder"] / "png.h5"
    attrs = base_attributes("features", 40, SIZE, "paper", ["a"])
    with SampleFileWriter(path, features_schema(40, SIZE, crop_encoding="png"), 4, attrs=attrs) as writer:
        writer.write_block(0, **{name: lzf[name] for name in features_schema(40, SIZE)})
    assert np.array_equal(read_all(path)["left"], lzf["left"]) and np.array_equal(read_all(path)["right"], lzf["right"])
    # the crops dominate the file: JPEG is well under 1/4 of LZF even at 75 px (the 224-px ratio is in results.md)
    ratio = prepared["jpeg"].stat().st_size / prepared["lzf"].stat().st_size
    assert ratio < 0.25, ratio


def test_bit_stable_across_reads_runs_resume_and_merge(synth_set, prepared, tmp_path):
    stored = _stored(prepared["jpeg"])
    assert stored == _stored(prepared["resumed"])  # an interrupted + resumed run wrote the same bytes
    assert _stored(prepared["jpeg"], "right") == _stored(prepared["resumed"], "right")
    with SampleFile(prepared["jpeg"], kind="features") as first, SampleFile(prepared["jpeg"], kind="features") as second:
        assert first.read(2, ["left"])["left"].tobytes() == second.read(2, ["left"])["left"].tobytes()
        assert np.array_equal(first.read_rows([1, 3], ["right"])["right"], second.read_rows([1, 3], ["right"])["right"])
    # two shards + merge: the crops' bytes are copied as they are
    records = prepared["records"]
    shards = [_prepare(synth_set, records, tmp_path / "features.h5", "jpeg", shard=f"{index}/2").out for index in (1, 2)]
    merged = merge_files(shards[::-1], tmp_path / "merged.h5")
    assert _stored(merged) == stored
    with h5py.File(merged, "r") as handle:
        assert crop_encoding(handle) == ("jpeg", QUALITY)


def test_reading_streams_one_sample_at_a_time(prepared):
    """Iterating over every sample never holds more than a few samples' pixels (flat memory)."""
    with h5py.File(prepared["jpeg"], "r") as handle:
        view = crop_dataset(handle, "left")
        assert isinstance(view, CropView) and view.shape == (4, 40, SIZE, SIZE, 3) and view.ndim == 5
        one_sample = 40 * SIZE * SIZE * 3
        assert view[1, 3].shape == (SIZE, SIZE, 3) and view[1:3].shape == (2, 40, SIZE, SIZE, 3)
        assert np.array_equal(view[1, 3], view[1][3])
        tracemalloc.start()
        try:
            total = 0
            for index in range(len(view)):
                total += int(view[index].sum(dtype=np.int64))
            _current, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
    assert total > 0
    assert peak < 3 * one_sample, (peak, one_sample)  # the whole left stack would be 4 samples
