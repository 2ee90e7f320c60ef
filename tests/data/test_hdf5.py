"""The one opener of HDF5 files (``open_hdf5``) and the import path of the file format."""

import ast
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from stadnet_keras.data import hdf5, hdf5_reader, hdf5_schema, hdf5_writer
from stadnet_keras.data.hdf5 import open_hdf5

PACKAGE = Path(hdf5.__file__).resolve().parents[1]


def _file_calls(path: Path) -> list[int]:
    """Lines of ``path`` that call a ``File`` (``h5py.File(``, ``_h5py().File(``, ``module.File(``,
    ``File(`` imported from h5py), however the h5py module object was reached."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    imported = {alias.asname or alias.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
                and (node.module or "").startswith("h5py") for alias in node.names if alias.name == "File"}
    return [node.lineno for node in ast.walk(tree) if isinstance(node, ast.Call) and (
        (isinstance(node.func, ast.Attribute) and node.func.attr == "File")
        or (isinstance(node.func, ast.Name) and node.func.id in imported))]


def test_only_data_hdf5_opens_hdf5_files():
    sources = [*PACKAGE.rglob("*.py"), *(PACKAGE.parent / "benchmarks").rglob("*.py"), *(PACKAGE.parent / "tools").rglob("*.py")]
    callers = sorted(str(path.relative_to(PACKAGE.parent)) for path in sources if _file_calls(path))
    assert callers == ["stadnet_keras/data/hdf5.py"]
    assert len(_file_calls(Path(hdf5.__file__))) == 1


def test_the_source_scan_sees_a_file_call_through_a_helper(tmp_path):
    spellings = {"direct.py": "import h5py\nh5py.File('a.h5', 'r')\n",
                 "helper.py": "def _h5py():\n    import h5py\n    return h5py\n\nwith _h5py().File('a.h5') as f:\n    pass\n",
                 "alias.py": "import h5py as hp\nhp.File('a.h5')\n",
                 "imported.py": "from h5py import File as Opener\nOpener('a.h5')\n",
                 "clean.py": "from stadnet_keras.data.hdf5 import open_hdf5\nopen_hdf5('a.h5')\n"}
    for name, text in spellings.items():
        (tmp_path / name).write_text(text)
    assert {name: bool(_file_calls(tmp_path / name)) for name in spellings} == {
        "direct.py": True, "helper.py": True, "alias.py": True, "imported.py": True, "clean.py": False}


def test_every_name_of_the_format_is_importable_from_data_hdf5():
    for name in hdf5.__all__:
        assert getattr(hdf5, name) is not None, name
    assert hdf5.SampleFileWriter is hdf5_writer.SampleFileWriter and hdf5.features_writer is hdf5_writer.features_writer
    assert hdf5.SampleFile is hdf5_reader.SampleFile and hdf5.check_file is hdf5_reader.check_file
    assert hdf5.base_attributes is hdf5_schema.base_attributes and hdf5.FORMAT_VERSION == 2
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        hdf5.nothing  # noqa: B018


def test_open_hdf5_passes_the_chunk_cache_and_reads_what_was_written(tmp_path):
    path = tmp_path / "cached.h5"
    with open_hdf5(path, "w") as handle:
        handle.create_dataset("pose", data=np.arange(6, dtype=np.float32).reshape(2, 3))
    with open_hdf5(path, what="features file", cache_bytes=8 * 2**20, cache_slots=100_003) as handle:
        _, slots, nbytes, _ = handle.id.get_access_plist().get_cache()
        assert (slots, nbytes) == (100_003, 8 * 2**20)
        assert handle["pose"][1].tolist() == [3.0, 4.0, 5.0]
    with open_hdf5(path, "r+") as handle:
        handle["pose"][0] = -1.0
    with h5py.File(path, "r") as plain:
        default = plain.id.get_access_plist().get_cache()[1:3]
    with open_hdf5(path, required=["pose"]) as handle:
        assert handle["pose"][0].tolist() == [-1.0, -1.0, -1.0]
        assert handle.id.get_access_plist().get_cache()[1:3] == default != (100_003, 8 * 2**20)  # h5py's when not asked
    with pytest.raises(ValueError, match=r"cached.h5: this HDF5 file lacks the datasets \['label'\]"):
        open_hdf5(path, required=["label"])


def test_open_hdf5_errors_are_one_line_except_the_os_errors_of_a_new_file(tmp_path):
    with pytest.raises(ValueError, match=r"missing.h5: features file not found .* Received: a path that does not exist"):
        open_hdf5(tmp_path / "missing.h5", what="features file")
    (tmp_path / "junk.h5").write_bytes(b"not HDF5 at all")
    with pytest.raises(ValueError, match=r"junk.h5: this weights file is not a readable HDF5 file \(truncated or corrupt\? 15"):
        open_hdf5(tmp_path / "junk.h5", what="weights file")
    with pytest.raises(OSError) as caught:  # no such folder: the operating system's error, for the caller to report
        open_hdf5(tmp_path / "no-folder" / "new.h5", "w")
    assert not isinstance(caught.value, ValueError)


def test_a_file_another_process_writes_is_reported_as_locked(tmp_path):
    path = tmp_path / "busy.h5"
    with h5py.File(path, "w") as handle:
        handle["label"] = np.zeros(2, np.int32)
    holder = subprocess.Popen([sys.executable, "-c", f"import h5py, sys, time\nh = h5py.File({str(path)!r}, 'r+')\n"
                               "print('open', flush=True)\ntime.sleep(60)"], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "open"
        with pytest.raises(ValueError, match=r"busy.h5: this embeddings file is open in another process \(HDF5 file "
                                             r"lock\); wait for that process to finish. Received: .*lock"):
            open_hdf5(path, what="embeddings file")
    finally:
        holder.kill()
        holder.wait()
    with open_hdf5(path, locking=False) as handle:  # the lock option reaches h5py
        assert handle["label"].shape == (2,)
