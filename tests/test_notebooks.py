"""The notebooks: stored without outputs, and every one executes in smoke mode.

One tiny synthetic pipeline run (``notebook_utils.smoke_pipeline``) is built once per
session and every notebook is pointed at it through its ``WORK_DIR`` parameter, so the
whole file stays within a few minutes on a 2-core CPU. Notebooks are executed with
nbclient in a kernel that runs this interpreter (a kernelspec written to a temporary
folder at test time, so nothing set up by hand is needed). The tables each notebook
stores are checked against values computed here from the files they came from.
"""

import csv
import json
import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest

_EXTRA = "the notebooks extra is not installed (pip install -e '.[notebooks]'; `make notebooks` does it)"
nbformat = pytest.importorskip("nbformat", reason=_EXTRA)
nbclient = pytest.importorskip("nbclient", reason=_EXTRA)
pytest.importorskip("ipykernel", reason=_EXTRA)

PROJECT_ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK_DIR = PROJECT_ROOT / "notebooks"
sys.path.insert(0, str(NOTEBOOK_DIR))  # notebook_utils lives next to the notebooks, not in the package
NOTEBOOKS = ("01_chalearn_isogd", "02_praxis", "03_static_hand_gestures", "04_depth_estimators", "05_stream_ablation")
KERNEL_NAME = "stadnet-notebook-test"
PHOTOS = PROJECT_ROOT.parent / "shared" / "data" / "gesture_photos"

# The paper's numbers, typed from its text (Table 1, Table 2, Results, §5.1.3 / §5.2.2).
PAPER_TABLE1 = [(86.69, 86.75), (80.96, 82.07), (64.40, 67.71), (59.70, 67.02), (62.02, 65.97), (60.81, 65.59)]
PAPER_TABLE2 = [99.60, 76.61]
PAPER_DEPTH_MSE = {"neck": 8.34e-4, "left": 4.50e-4, "right": 6.83e-4}


# ----------------------------------------------------------------------------- helpers


def _read_notebook(name):
    return nbformat.read(NOTEBOOK_DIR / f"{name}.ipynb", as_version=4)


def _parameters_cell(notebook):
    cells = [cell for cell in notebook.cells if "parameters" in cell.metadata.get("tags", [])]
    assert len(cells) == 1, "exactly one cell tagged 'parameters'"
    return cells[0]


def _parameter_names(cell):
    names = []
    for line in cell.source.splitlines():
        head = line.split("#", 1)[0]
        if "=" in head and not head.startswith((" ", "\t")):
            names.append(head.split("=", 1)[0].strip())
    return names


def _inject(notebook, parameters):
    """Papermill's convention: a cell tagged ``injected-parameters`` right after ``parameters``."""
    index = notebook.cells.index(_parameters_cell(notebook))
    source = "\n".join(f"{name} = {value!r}" for name, value in parameters.items())
    cell = nbformat.v4.new_code_cell(source)
    cell.metadata["tags"] = ["injected-parameters"]
    notebook.cells.insert(index + 1, cell)


def _outputs_text(notebook):
    """Text of every stream / text output, in order."""
    texts = []
    for cell in notebook.cells:
        for output in cell.get("outputs", []):
            if output.get("output_type") == "stream" and output.get("name") == "stdout":
                texts.append(output["text"])
            elif output.get("output_type") in ("execute_result", "display_data") and "text/plain" in output.get("data", {}):
                if "image/png" not in output["data"]:
                    texts.append(output["data"]["text/plain"])
    return "".join(texts)


def _png_outputs(notebook):
    return sum("image/png" in output.get("data", {}) for cell in notebook.cells for output in cell.get("outputs", []))


def _assert_png(path):
    assert path.is_file(), path
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", path


def _read_csv(path):
    with open(path, newline="", encoding="utf-8") as stream:
        return list(csv.DictReader(stream))


# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="session")
def kernel(tmp_path_factory):
    """A kernelspec that starts this interpreter's ipykernel (found through JUPYTER_PATH)."""
    root = tmp_path_factory.mktemp("jupyter")
    spec_dir = root / "kernels" / KERNEL_NAME
    spec_dir.mkdir(parents=True)
    spec = {"argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
            "display_name": "stadnet-keras test kernel", "language": "python"}
    (spec_dir / "kernel.json").write_text(json.dumps(spec))
    previous = {key: os.environ.get(key) for key in ("JUPYTER_PATH", "TF_CPP_MIN_LOG_LEVEL", "CUDA_VISIBLE_DEVICES",
                                                     "MPLBACKEND", "PYTHONPATH")}
    os.environ["JUPYTER_PATH"] = os.pathsep.join(filter(None, [str(root), previous["JUPYTER_PATH"]]))
    os.environ["TF_CPP_MIN_LOG_LEVEL"] = "2"
    os.environ["CUDA_VISIBLE_DEVICES"] = ""
    os.environ["MPLBACKEND"] = "Agg"
    os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(PROJECT_ROOT), previous["PYTHONPATH"]]))
    yield KERNEL_NAME
    for key, value in previous.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory):
    """The one tiny pipeline run shared by every notebook."""
    import notebook_utils as nbu

    smoke = nbu.smoke_pipeline(tmp_path_factory.mktemp("notebooks") / "smoke")
    assert smoke.complete()
    return smoke


#: where ``make notebooks`` wants the executed notebooks (a git-ignored folder of the repo)
NOTEBOOK_OUT_VARIABLE = "STADNET_NOTEBOOK_OUT"


def _executed_root(tmp_path_factory):
    """``$STADNET_NOTEBOOK_OUT`` when set (``make notebooks``: notebooks/executed), else a temporary folder."""
    wanted = os.environ.get(NOTEBOOK_OUT_VARIABLE)
    if not wanted:
        return tmp_path_factory.mktemp("notebook_outputs")
    root = Path(wanted)
    root = root if root.is_absolute() else PROJECT_ROOT / root
    root.mkdir(parents=True, exist_ok=True)
    return root


@pytest.fixture(scope="session")
def execute(kernel, tmp_path_factory):
    """``execute(name, **parameters) -> (executed notebook, its OUT_DIR)``: ``ROOT/NAME.ipynb`` (with outputs)
    and ``ROOT/NAME/`` (its tables and figures), ROOT from :func:`_executed_root`."""
    root = _executed_root(tmp_path_factory)

    def run(name, **parameters):
        out_dir = root / name
        notebook = _read_notebook(name)
        _inject(notebook, {**parameters, "OUT_DIR": str(out_dir)})
        client = nbclient.NotebookClient(notebook, kernel_name=kernel, timeout=600, allow_errors=False,
                                         resources={"metadata": {"path": str(NOTEBOOK_DIR)}})
        client.execute()
        nbformat.write(notebook, root / f"{name}.ipynb")
        return notebook, out_dir

    return run


def _first_line(notebook):
    text = _outputs_text(notebook).strip()
    return text.splitlines()[0] if text else ""


def _check_smoke_header(notebook, table, on="the synthetic set"):
    first = _first_line(notebook)
    assert first.startswith(f"SMOKE RUN on {on}"), first
    assert "NOT a reproduction of the paper" in first
    assert table["smoke"] is True
    assert table["mode_line"] in first


# ----------------------------------------------------------------------------- stored form


def test_stored_notebooks_have_no_outputs_and_a_parameters_cell():
    for name in NOTEBOOKS:
        notebook = _read_notebook(name)
        nbformat.validate(notebook)
        assert notebook.metadata["kernelspec"]["name"] == "python3"
        for cell in notebook.cells:
            if cell.cell_type == "code":
                assert cell.outputs == [], f"{name}: outputs must be stripped"
                assert cell.execution_count is None, f"{name}: execution counts must be stripped"
        names = _parameter_names(_parameters_cell(notebook))
        assert "SMOKE" in names and "OUT_DIR" in names, (name, names)
        if name != "04_depth_estimators":
            assert "WORK_DIR" in names, (name, names)
        # the parameters cell is the first code cell, so injected values override defaults
        first_code = next(cell for cell in notebook.cells if cell.cell_type == "code")
        assert "parameters" in first_code.metadata.get("tags", [])


def test_make_notebooks_keeps_the_executed_notebooks_in_a_git_ignored_folder(tmp_path, tmp_path_factory, monkeypatch):
    import re
    import subprocess

    makefile = (PROJECT_ROOT / "Makefile").read_text()
    folder = re.search(r"^NOTEBOOK_OUT \?= (\S+)$", makefile, re.M).group(1)
    assert f'{NOTEBOOK_OUT_VARIABLE}="$(abspath $(NOTEBOOK_OUT))"' in makefile and "ls -1" in makefile
    ignored = subprocess.run(["git", "check-ignore", "-q", f"{folder}/01_chalearn_isogd.ipynb"], cwd=PROJECT_ROOT)
    assert ignored.returncode == 0, f"{folder}/ must be git-ignored"
    monkeypatch.setenv(NOTEBOOK_OUT_VARIABLE, str(tmp_path / "executed"))
    assert _executed_root(tmp_path_factory) == tmp_path / "executed" and (tmp_path / "executed").is_dir()
    monkeypatch.delenv(NOTEBOOK_OUT_VARIABLE)
    assert PROJECT_ROOT not in _executed_root(tmp_path_factory).parents  # plain pytest: a temporary folder


def test_stored_notebooks_match_the_build_script(tmp_path):
    sys.path.insert(0, str(NOTEBOOK_DIR))
    try:
        import build_notebooks
    finally:
        sys.path.remove(str(NOTEBOOK_DIR))
    assert build_notebooks.main(["--out", str(tmp_path)]) == 0
    for name in NOTEBOOKS:
        assert (tmp_path / f"{name}.ipynb").read_text() == (NOTEBOOK_DIR / f"{name}.ipynb").read_text(), (
            f"{name}.ipynb differs from what notebooks/build_notebooks.py writes; rebuild it")
    assert sorted(path.stem for path in NOTEBOOK_DIR.glob("*.ipynb")) == sorted(NOTEBOOKS)


def test_zero_stream_copy(smoke_run, tmp_path):
    import h5py

    import notebook_utils as nbu

    hands = nbu.zero_stream_copy(smoke_run.embeddings, tmp_path / "no_hands.h5", "hands")
    pose = nbu.zero_stream_copy(smoke_run.embeddings, tmp_path / "no_pose.h5", "pose")
    with h5py.File(smoke_run.embeddings, "r") as original, h5py.File(hands, "r") as a, h5py.File(pose, "r") as b:
        assert np.any(original["left_embedding"][...] != 0) and np.any(original["pose"][...] != 0)
        for name in ("left_embedding", "right_embedding", "static_left", "static_right"):
            assert not np.any(a[name][...]), name
            np.testing.assert_array_equal(b[name][...], original[name][...])
        assert not np.any(b["pose"][...])
        np.testing.assert_array_equal(a["pose"][...], original["pose"][...])
        np.testing.assert_array_equal(b.attrs["pose_mean"], np.zeros_like(original.attrs["pose_mean"]))
        np.testing.assert_array_equal(b.attrs["pose_std"], np.ones_like(original.attrs["pose_std"]))
        np.testing.assert_array_equal(a.attrs["pose_mean"], original.attrs["pose_mean"])
        for name in ("label", "split", "length", "video"):
            np.testing.assert_array_equal(a[name][...], original[name][...])
    with pytest.raises(ValueError, match="stream"):
        nbu.zero_stream_copy(smoke_run.embeddings, tmp_path / "x.h5", "video")


# ----------------------------------------------------------------------------- execution


def _check_classification_table(table, evaluation_dir, run_dir):
    metrics = json.loads((evaluation_dir / "metrics.json").read_text())
    this = table["this_run"]
    assert 0.0 <= this["top1_test"] <= 1.0
    assert this["top1_test"] == metrics["top1_by_split"]["test"] == metrics["top1_accuracy"]
    rows = _read_csv(evaluation_dir / "predictions.csv")
    assert len(rows) == metrics["num_samples"] == this["num_samples"]
    correct = [int(row["label"]) == int(row["predicted"]) for row in rows]
    assert math.isclose(this["top1"], sum(correct) / len(correct))
    classes = json.loads((run_dir / "class_names.json").read_text())
    assert math.isclose(this["chance"], 1.0 / len(classes))
    history = _read_csv(run_dir / "history.csv")
    phases = []
    for row in history:
        if not phases or phases[-1] != row["phase"]:
            phases.append(row["phase"])
    assert [entry["phase"] for entry in table["phases"]] == phases
    assert phases[-4:] == ["head", "last_rnn", "all_rnn", "all"]
    assert sum(entry["epochs"] for entry in table["phases"]) == len(history)


def test_01_chalearn_isogd(execute, smoke_run):
    notebook, out = execute("01_chalearn_isogd", WORK_DIR=str(smoke_run.work_dir))
    table = json.loads((out / "table.json").read_text())
    _check_smoke_header(notebook, table)
    assert [(row["valid_percent"], row["test_percent"]) for row in table["paper_rows"]] == PAPER_TABLE1
    assert "StaDNet" in table["paper_rows"][0]["method"]
    _check_classification_table(table, smoke_run.evaluation_dir, smoke_run.run_dir)
    assert "SYNTHETIC" in table["this_run"]["method"]
    synth_lists = {split: sum(1 for line in (smoke_run.synth / f"{split}_list.txt").read_text().splitlines() if line.strip())
                   for split in ("train", "valid", "test")}
    assert table["split_sizes"]["this_data"] == synth_lists
    results = (out / "results.md").read_text()
    assert "| 86.69 | 86.75 |" in results and "SMOKE RUN" in results
    for figure in ("confusion.png", "training_curves.png"):
        _assert_png(out / figure)
    assert _png_outputs(notebook) >= 2


def test_02_praxis(execute, smoke_run):
    notebook, out = execute("02_praxis", WORK_DIR=str(smoke_run.work_dir))
    table = json.loads((out / "table.json").read_text())
    _check_smoke_header(notebook, table)
    assert [row["test_percent"] for row in table["paper_rows"]] == PAPER_TABLE2
    assert table["paper_data"] == {"videos": 1247, "classes": 14, "test_videos": 501}
    _check_classification_table(table, smoke_run.evaluation_dir, smoke_run.run_dir)
    manifest = _read_csv(smoke_run.synth / "manifest.csv")
    assert table["data"]["videos"] == len(manifest)
    assert table["data"]["classes"] == len({row["label"] for row in manifest})
    assert table["data"]["splits"]["test"] == sum(row["split"] == "test" for row in manifest)
    assert "| 99.60 |" in (out / "results.md").read_text()
    for figure in ("confusion.png", "training_curves.png"):
        _assert_png(out / figure)


def test_03_static_hand_gestures(execute, smoke_run):
    notebook, out = execute("03_static_hand_gestures", WORK_DIR=str(smoke_run.work_dir), EPOCHS=1)
    table = json.loads((out / "table.json").read_text())
    _check_smoke_header(notebook, table, on="a few real photos" if PHOTOS.is_dir() else "the synthetic set")
    assert table["paper"]["accuracy_percent"] == 98.9
    assert table["paper"]["test_images"] == 4190 and table["paper"]["classes"] == 10
    this = table["this_run"]
    if PHOTOS.is_dir():
        assert table["source"] == "gesture_photos"
        assert sorted(this["class_names"]) == sorted(path.name for path in PHOTOS.iterdir() if path.is_dir())
        images = sum(1 for path in PHOTOS.rglob("*") if path.suffix.lower() in (".jpg", ".jpeg", ".png"))
        assert this["num_evaluated"] + this["num_train"] == images
        assert "REAL photos" in _outputs_text(notebook)
        static_dir = out / "static_photos"
    else:
        assert table["source"] == "synthetic crops"
        assert "SYNTHETIC hand crops" in _outputs_text(notebook)
        static_dir = smoke_run.static_dir
    metrics = json.loads((static_dir / "metrics.json").read_text())
    counts = np.asarray(this["confusion_counts"])
    assert counts.sum() == this["num_evaluated"] == metrics["num_evaluated"]
    assert 0.0 <= this["accuracy"] <= 1.0
    assert this["accuracy"] == metrics["accuracy"]
    assert math.isclose(this["accuracy"], np.trace(counts) / counts.sum())
    assert math.isclose(this["chance"], 1.0 / len(this["class_names"]))
    assert math.isclose(this["majority_baseline"], counts.sum(axis=1).max() / counts.sum())
    assert "98.9" in (out / "results.md").read_text()
    _assert_png(out / "confusion.png")


def test_04_depth_estimators(execute):
    notebook, out = execute("04_depth_estimators", N_POSES=1500)
    table = json.loads((out / "table.json").read_text())
    _check_smoke_header(notebook, table, on="freshly generated poses")
    assert table["paper_mse"] == PAPER_DEPTH_MSE
    shipped = json.loads((PROJECT_ROOT / "weights" / "depth" / "metrics.json").read_text())["estimators"]
    for key in ("neck", "left", "right"):
        for name in ("mse_m2", "rmse_cm", "mae_cm", "constant_mean_rmse_cm"):
            assert table["shipped"][key][name] == shipped[key][name], (key, name)
        fresh = table["fresh"]["estimators"][key]
        assert 0 < fresh["rows"] <= table["fresh"]["n_poses"] == 1500
        assert math.isclose(fresh["rmse_cm"], 100 * math.sqrt(fresh["mse_m2"]), rel_tol=1e-9)
        # trained estimators must beat predicting the training mean on unseen poses
        assert fresh["rmse_cm"] < fresh["constant_mean_rmse_cm"], key
        bins = table["fresh"]["by_distance"][key]
        assert bins and sum(b["rows"] for b in bins) <= fresh["rows"]
    results = (out / "results.md").read_text()
    assert "8.34e-04" in results and "units" in results
    for figure in ("scatter.png", "error_vs_distance.png"):
        _assert_png(out / figure)


def test_05_stream_ablation(execute, smoke_run):
    import h5py
    import yaml

    notebook, out = execute("05_stream_ablation", WORK_DIR=str(smoke_run.work_dir), STREAM_CLIPS=2)
    table = json.loads((out / "table.json").read_text())
    _check_smoke_header(notebook, table)
    classes = json.loads((smoke_run.run_dir / "class_names.json").read_text())
    assert math.isclose(table["chance"], 1.0 / len(classes))
    arms = {arm["arm"]: arm for arm in table["arms"]}
    assert sorted(arms) == ["fused", "hands_only", "pose_only"]
    fused = json.loads((smoke_run.evaluation_dir / "metrics.json").read_text())
    assert arms["fused"]["top1_test"] == fused["top1_accuracy"]
    fused_config = yaml.safe_load((smoke_run.run_dir / "config.yaml").read_text())
    for arm, zeroed in (("pose_only", "left_embedding"), ("hands_only", "pose")):
        metrics = json.loads((out / arm / "evaluation" / "metrics.json").read_text())
        assert 0.0 <= arms[arm]["top1_test"] <= 1.0
        assert arms[arm]["top1_test"] == metrics["top1_accuracy"]
        rows = _read_csv(out / arm / "evaluation" / "predictions.csv")
        assert math.isclose(metrics["top1_accuracy"], np.mean([r["label"] == r["predicted"] for r in rows]))
        with h5py.File(out / f"embeddings_{arm}.h5", "r") as handle:
            assert not np.any(handle[zeroed][...]), (arm, zeroed)
        # same code: the arm's config is the fused run's, apart from the data paths
        config = yaml.safe_load((out / arm / "config.yaml").read_text())
        assert {k: v for k, v in config.items() if k != "data"} == {k: v for k, v in fused_config.items() if k != "data"}
    names = (smoke_run.synth / "classes.txt").read_text().split()
    trajectories = {name.split("-", 1)[0] for name in names}
    shapes = {name.split("-", 1)[1] for name in names}
    assert math.isclose(arms["pose_only"]["design_ceiling"], 1.0 / len(shapes))
    assert math.isclose(arms["hands_only"]["design_ceiling"], 1.0 / len(trajectories))
    streaming = table["streaming"]
    assert streaming is not None and len(streaming["truth"]) == 2
    assert 0.0 <= streaming["spotting"]["precision"] <= 1.0 and 0.0 <= streaming["spotting"]["recall"] <= 1.0
    _assert_png(out / "stream_spotting.png")
    assert "chance" in (out / "results.md").read_text().lower()
