"""Hand crops stored as images inside HDF5: JPEG or PNG per crop, decoded transparently.

A features file keeps its hand crops ``left`` / ``right`` in one of three encodings
(``prepare.crop_encoding``):

=========  ====================================  =========================================
encoding   stored as                             read back
=========  ====================================  =========================================
``lzf``    ``(N, T, S, S, 3)`` uint8, one chunk  the pixels written (the default, as
           per sample, LZF                       before this module)
``png``    ``(N, T)`` variable-length uint8      the pixels written, exactly (lossless)
           (h5py vlen), one PNG per crop
``jpeg``   ``(N, T)`` variable-length uint8,     pixels within the JPEG error of quality
           one baseline JPEG per crop (4:2:0)    ``prepare.jpeg_quality`` (default 90)
=========  ====================================  =========================================

An encoded dataset carries the attributes ``encoding`` (``"jpeg"`` / ``"png"``),
``quality`` (the JPEG quality, 0 for PNG) and ``crop_shape`` (``[S, S, 3]``). An
all-zero crop (an absent hand, or padding) is stored as zero bytes and read back as
zeros, so "absent = all-zero crop" (what ``stadnet embed`` and the full model rely on)
holds exactly for every encoding. Crops are RGB in memory and standard (BGR-ordered
for OpenCV) images on disk, so ``cv2.imdecode`` of a stored crop shows the hand.

**Reading** goes through :func:`crop_dataset`: for an encoded dataset it returns a
:class:`CropView` that indexes like the uint8 dataset it stands for (``view[i]``,
``view[i, t]``, ``view[a:b]``, ``view.shape == (N, T, S, S, 3)``) and decodes only the
crops asked for, so reading stays streaming (memory of the rows read, never the file).
Decoding is deterministic: the same bytes give the same pixels on every read and in
every process (libjpeg / libpng of the pinned OpenCV wheel), and encoding is too (the
same pixels give the same bytes), so two ``prepare`` runs write the same file and a
resumed run equals an uninterrupted one.

**Copying** (``prepare`` moving a part into its store, ``stadnet merge``) copies the
encoded bytes of each crop as they are (:func:`stadnet_keras.data.chunks.copy_rows`):
nothing is decoded or re-encoded.

Example:
>>> from stadnet_keras.data.hdf5 import open_hdf5
>>> with open_hdf5("features.h5", what="features file") as handle:  # doctest: +SKIP
...     crops = crop_dataset(handle, "left")        # an h5py dataset (lzf) or a CropView (jpeg / png)
...     first_video = crops[0]                      # (T, S, S, 3) uint8, decoded
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

#: Values of ``prepare.crop_encoding``.
ENCODINGS = ("lzf", "jpeg", "png")
#: ``prepare.jpeg_quality`` by default: 90 gave a PSNR of 46.5 dB on the crops of 8 real IsoGD
#: clips at 224 px, at 1/12 of their LZF bytes (``benchmarks/project_isogd.py``, results.md).
DEFAULT_JPEG_QUALITY = 90
#: The datasets that hold crops.
CROP_DATASETS = ("left", "right")
#: PNG compression level (OpenCV's default, 1 = fast .. 9 = small): lossless whatever the level.
PNG_LEVEL = 3


def _cv2():
    import cv2

    return cv2


def check_encoding(encoding: str, quality: int = DEFAULT_JPEG_QUALITY) -> tuple[str, int]:
    """``(encoding, quality)`` checked; quality is 0 unless the encoding is JPEG.

    Raises:
        ValueError: an unknown encoding, or a JPEG quality outside 1..100.

    Example:
    >>> check_encoding("jpeg", 90), check_encoding("png", 90)
    (('jpeg', 90), ('png', 0))
    """
    if encoding not in ENCODINGS:
        raise ValueError(f"crop encoding must be one of {', '.join(ENCODINGS)}. Received: {encoding!r}")
    if encoding != "jpeg":
        return encoding, 0
    if isinstance(quality, bool) or not isinstance(quality, (int, np.integer)) or not 1 <= int(quality) <= 100:
        raise ValueError(f"JPEG quality must be an integer in 1..100. Received: {quality!r}")
    return encoding, int(quality)


def crop_dtype(encoding: str = "lzf", quality: int = DEFAULT_JPEG_QUALITY) -> str:
    """The schema dtype of the crop datasets: ``"u1"`` (lzf), ``"png"`` or ``"jpeg:<quality>"``.

    Example:
    >>> crop_dtype("lzf"), crop_dtype("png"), crop_dtype("jpeg", 85)
    ('u1', 'png', 'jpeg:85')
    """
    encoding, quality = check_encoding(encoding, quality)
    return {"lzf": "u1", "png": "png"}.get(encoding, f"jpeg:{quality}")


def parse_crop_dtype(dtype) -> tuple[str, int] | None:
    """``(encoding, quality)`` of an encoded schema dtype, ``None`` for any other dtype.

    Example:
    >>> parse_crop_dtype("jpeg:90"), parse_crop_dtype("png"), parse_crop_dtype("u1")
    (('jpeg', 90), ('png', 0), None)
    """
    if not isinstance(dtype, str):
        return None
    if dtype == "png":
        return "png", 0
    if dtype.startswith("jpeg:"):
        return check_encoding("jpeg", int(dtype.split(":", 1)[1]))
    return None


# --------------------------------------------------------------------------- one crop
def encode_crop(image: np.ndarray, encoding: str, quality: int = DEFAULT_JPEG_QUALITY) -> np.ndarray:
    """One ``(S, S, 3)`` uint8 RGB crop as JPEG / PNG bytes (``(n,)`` uint8; empty for an all-zero crop).

    Raises:
        ValueError: the image is not ``(S, S, 3)`` uint8, or the encoding is ``lzf``.
    """
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[-1] != 3 or image.dtype != np.uint8:
        raise ValueError(f"encode_crop: expected an (S, S, 3) uint8 crop. Received: shape {image.shape}, dtype {image.dtype}")
    encoding, quality = check_encoding(encoding, quality)
    if encoding == "lzf":
        raise ValueError("encode_crop: lzf crops are stored as arrays, not encoded one by one. Received: encoding='lzf'")
    if not image.any():
        return np.zeros(0, np.uint8)
    cv2 = _cv2()
    bgr = np.ascontiguousarray(image[..., ::-1])
    if encoding == "jpeg":
        ok, payload = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, quality])
    else:
        ok, payload = cv2.imencode(".png", bgr, [cv2.IMWRITE_PNG_COMPRESSION, PNG_LEVEL])
    if not ok:
        raise ValueError(f"encode_crop: OpenCV could not encode a {image.shape} crop as {encoding}. Received: imencode failed")
    return np.asarray(payload, np.uint8).reshape(-1)


def decode_crop(payload, crop_shape: Sequence[int]) -> np.ndarray:
    """The ``(S, S, 3)`` uint8 RGB crop of stored bytes (zeros for empty bytes).

    Raises:
        ValueError: the bytes are not an image of ``crop_shape``.
    """
    crop_shape = tuple(int(side) for side in crop_shape)
    payload = np.asarray(payload, np.uint8).reshape(-1)
    if payload.size == 0:
        return np.zeros(crop_shape, np.uint8)
    cv2 = _cv2()
    bgr = cv2.imdecode(payload, cv2.IMREAD_COLOR)
    if bgr is None or bgr.shape != crop_shape:
        found = None if bgr is None else bgr.shape
        raise ValueError(f"decode_crop: stored crop bytes are not a {crop_shape} image. Received: {found} from {payload.size} bytes")
    return np.ascontiguousarray(bgr[..., ::-1])


def encode_crops(images: np.ndarray, encoding: str, quality: int = DEFAULT_JPEG_QUALITY) -> np.ndarray:
    """``(..., S, S, 3)`` uint8 crops -> an object array ``(...)`` of encoded bytes (as h5py vlen takes them)."""
    images = np.asarray(images)
    lead = images.shape[:-3]
    flat = images.reshape((-1,) + images.shape[-3:])
    encoded = np.empty(flat.shape[0], object)
    for index, image in enumerate(flat):
        encoded[index] = encode_crop(image, encoding, quality)
    return encoded.reshape(lead)


def decode_crops(payloads: np.ndarray, crop_shape: Sequence[int]) -> np.ndarray:
    """An object array ``(...)`` of stored bytes -> ``(..., S, S, 3)`` uint8 crops."""
    payloads = np.asarray(payloads, dtype=object)
    crop_shape = tuple(int(side) for side in crop_shape)
    flat = payloads.reshape(-1)
    result = np.zeros((flat.size,) + crop_shape, np.uint8)
    for index, payload in enumerate(flat):
        if len(payload):
            result[index] = decode_crop(payload, crop_shape)
    return result.reshape(payloads.shape + crop_shape)


# --------------------------------------------------------------------------- datasets
def create_crop_dataset(file, name: str, num_samples: int, shape: Sequence[int], dtype: str):
    """Create the encoded crop dataset ``name`` (``(N, T)`` vlen uint8, one chunk per sample) with its attributes.

    Args:
        file: an open, writable h5py file.
        name: ``left`` / ``right``.
        num_samples: ``N``.
        shape: the per-sample shape of the crops, ``(T, S, S, 3)``.
        dtype: the schema dtype (:func:`crop_dtype`, encoded).
    """
    import h5py

    encoding, quality = parse_crop_dtype(dtype)
    steps, crop_shape = int(shape[0]), [int(side) for side in shape[1:]]
    dataset = file.create_dataset(name, shape=(int(num_samples), steps), dtype=h5py.vlen_dtype(np.uint8),
                                  chunks=(1, steps) if num_samples else None)
    dataset.attrs["encoding"] = encoding
    dataset.attrs["quality"] = int(quality)
    dataset.attrs["crop_shape"] = np.asarray(crop_shape, np.int64)
    return dataset


def is_encoded(dataset) -> bool:
    """Whether an h5py dataset holds encoded crops (has an ``encoding`` attribute)."""
    return "encoding" in dataset.attrs and "crop_shape" in dataset.attrs


def schema_entry(dataset) -> tuple[tuple, str] | None:
    """``(per-sample shape, schema dtype)`` of an encoded crop dataset, ``None`` for any other dataset.

    Example:
    >>> schema_entry(handle["left"])  # doctest: +SKIP
    ((40, 224, 224, 3), 'jpeg:90')
    """
    if not is_encoded(dataset):
        return None
    encoding = dataset.attrs["encoding"]
    encoding = encoding.decode() if isinstance(encoding, bytes) else str(encoding)
    crop_shape = tuple(int(side) for side in dataset.attrs["crop_shape"])
    return (int(dataset.shape[1]),) + crop_shape, crop_dtype(encoding, int(dataset.attrs["quality"]) or DEFAULT_JPEG_QUALITY)


class CropView:
    """An encoded crop dataset seen as the ``(N, T, S, S, 3)`` uint8 dataset it stands for.

    Indexing with integers and slices on the first two axes decodes just those crops
    (``view[i]`` -> ``(T, S, S, 3)``, ``view[a:b]`` -> ``(b - a, T, S, S, 3)``,
    ``view[i, t]`` -> ``(S, S, 3)``; a list of rows works too); further axes are applied
    to the decoded pixels.

    Args:
        dataset: an h5py dataset made by :func:`create_crop_dataset`.

    Example:
    >>> view = CropView(handle["left"])  # doctest: +SKIP
    >>> view.shape, view[3].shape        # doctest: +SKIP
    ((100, 40, 224, 224, 3), (40, 224, 224, 3))
    """

    dtype = np.dtype(np.uint8)

    def __init__(self, dataset):
        self.dataset = dataset
        self.crop_shape = tuple(int(side) for side in dataset.attrs["crop_shape"])
        encoding = dataset.attrs["encoding"]
        self.encoding = encoding.decode() if isinstance(encoding, bytes) else str(encoding)
        self.quality = int(dataset.attrs["quality"])

    @property
    def shape(self) -> tuple:
        return tuple(self.dataset.shape) + self.crop_shape

    @property
    def ndim(self) -> int:
        return len(self.shape)

    def __len__(self) -> int:
        return int(self.dataset.shape[0])

    def __getitem__(self, key):
        key = key if isinstance(key, tuple) else (key,)
        if any(item is Ellipsis for item in key):
            if key != (Ellipsis,):
                raise ValueError(f"CropView: only view[...] takes an Ellipsis. Received: {key!r}")
            key = (slice(None),)
        stored, pixels = key[:2], key[2:]
        payloads = self.dataset[stored if len(stored) > 1 else stored[0]]
        if isinstance(payloads, np.ndarray) and payloads.dtype == object:
            decoded = decode_crops(payloads, self.crop_shape)
        else:  # one crop
            decoded = decode_crop(payloads, self.crop_shape)
        return decoded[(Ellipsis,) + pixels] if pixels else decoded

    def read_stored(self, rows) -> np.ndarray:
        """The stored bytes of rows ``rows`` (object array ``(len(rows), T)``), nothing decoded."""
        return self.dataset[rows]


def crop_dataset(group, name: str):
    """Dataset ``name`` of an open file as uint8 pixels: the h5py dataset itself, or a :class:`CropView` when encoded."""
    dataset = group[name]
    return CropView(dataset) if is_encoded(dataset) else dataset


def dataset_shape(dataset) -> tuple:
    """The logical shape of a dataset (an encoded crop dataset's ``(N, T, S, S, 3)``)."""
    return CropView(dataset).shape if is_encoded(dataset) else tuple(dataset.shape)


def crop_encoding(group) -> tuple[str, int]:
    """``(encoding, quality)`` of a features file's crops (``("lzf", 0)`` when stored as arrays)."""
    if "left" in group and is_encoded(group["left"]):
        view = CropView(group["left"])
        return view.encoding, view.quality
    return "lzf", 0
