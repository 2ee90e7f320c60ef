"""The StaDNet pipeline as one plan of ``stadnet`` commands, and the one executor that runs it.

``synth -> prepare -> train-static -> embed -> train -> evaluate -> predict``: :func:`plan`
returns the ordered :class:`Step` s (title, the ``stadnet`` argv, the "done" marker) for
``stadnet demo`` (``make demo``), ``stadnet paper`` (``make train-chalearn`` /
``make train-praxis``) and the notebooks' smoke run (``notebook_utils.smoke_pipeline``);
:func:`run_steps` executes a plan: it prints each command, skips a step whose marker
exists, runs the others in this process through :func:`stadnet_keras.cli.main`, and stops
at the first failure with a one-line :class:`StepFailed` naming the step.

Every step passes the same pipeline config (``--config PRESET`` and the ``--set``
settings of the sections the command reads) to ``prepare``, ``train-static``,
``embed``, ``train`` and ``predict``, so the crop size, the frames per clip and the
backend are stated once, in the preset or in one ``--set``.

**Done markers.** A step is done when its marker exists: the file its command publishes
last, atomically, once its work has succeeded, so a killed command leaves none and a
rerun of the plan resumes at the first unfinished step (the commands themselves resume
within a step):

==============  ==============================================
step            marker
==============  ==============================================
synth           ``OUT/synth/synth.json``
prepare         ``OUT/features.h5``
train-static    ``OUT/static/static_detector.keras``
embed           ``OUT/embeddings.h5``
train           ``OUT/train/head.keras``
evaluate        ``OUT/evaluation/metrics.json``
predict         ``OUT/prediction.json``
==============  ==============================================

Example:
```python
from stadnet_keras.pipeline import plan, run_steps
steps = plan("demo_output", config="demo", synth={"classes": "2x2", "videos-per-class": 3})
run_steps(steps)
```
"""

from __future__ import annotations

import dataclasses
import shlex
import time
from pathlib import Path
from typing import Callable, Mapping, Sequence

#: the config sections each command reads (``train`` gets every setting, so the run's
#: ``config.yaml`` records the whole pipeline config)
SECTIONS = {
    "prepare": ("prepare", "depth"),
    "train-static": ("prepare", "static_detector"),
    "embed": ("prepare", "static_detector"),
    "predict": ("prepare", "depth"),
}
#: how ``prepare`` reads the data
DATA_FORMATS = ("manifest", "isogd")


@dataclasses.dataclass(frozen=True)
class Step:
    """One ``stadnet`` command of a plan.

    Args:
        title: what the step does (printed above the command).
        argv: the ``stadnet`` arguments, the sub-command first.
        done: the marker (module docstring); ``None``: the step always runs.
    """

    title: str
    argv: tuple[str, ...]
    done: Path | None

    @property
    def name(self) -> str:
        """The sub-command, e.g. ``"prepare"``."""
        return self.argv[0]

    @property
    def command(self) -> str:
        """The command line a user would type."""
        return f"stadnet {shlex.join(self.argv)}"

    def is_done(self) -> bool:
        return self.done is not None and self.done.exists()


@dataclasses.dataclass(frozen=True)
class PipelineLayout:
    """The folders and files of a pipeline run in ``work_dir`` (the same for demo, paper and smoke)."""

    work_dir: Path

    @property
    def synth(self) -> Path:
        return self.work_dir / "synth"

    @property
    def features(self) -> Path:
        return self.work_dir / "features.h5"

    @property
    def static_dir(self) -> Path:
        return self.work_dir / "static"

    @property
    def static_detector(self) -> Path:
        return self.static_dir / "static_detector.keras"

    @property
    def embeddings(self) -> Path:
        return self.work_dir / "embeddings.h5"

    @property
    def run_dir(self) -> Path:
        return self.work_dir / "train"

    @property
    def evaluation_dir(self) -> Path:
        return self.work_dir / "evaluation"

    @property
    def prediction(self) -> Path:
        return self.work_dir / "prediction.json"

    @property
    def overlay(self) -> Path:
        return self.work_dir / "prediction.webm"

    def complete(self) -> bool:
        """True when the run has a trained head and an evaluation."""
        return (self.run_dir / "head.keras").is_file() and (self.evaluation_dir / "metrics.json").is_file()


class StepFailed(RuntimeError):
    """A step whose command exited non-zero (``step``, ``code``); the message is one line."""

    def __init__(self, step: Step, code: int):
        self.step, self.code = step, int(code)
        super().__init__(
            f"step '{step.title}' failed: `stadnet {step.name}` exited with status {code} (its error is above); "
            "fix it and rerun the same command to resume"
        )


def _options(mapping: Mapping[str, object] | None) -> list[str]:
    """``{"videos-per-class": 3}`` -> ``["--videos-per-class", "3"]``."""
    return [item for key, value in (mapping or {}).items() for item in (f"--{key}", str(value))]


def _config_argv(command: str, config: str, settings: Sequence[str]) -> list[str]:
    """``--config CONFIG`` and the ``--set`` settings of the sections ``command`` reads."""
    sections = SECTIONS.get(command)
    chosen = [item for item in settings if sections is None or item.split(".", 1)[0] in sections]
    return ["--config", str(config)] + [word for item in chosen for word in ("--set", item)]


def _synthetic_class_labels(synth: Mapping[str, object]) -> str:
    """``"1,2,...,C"``: the IsoGD-format labels of the synthetic classes (``prepare --classes``)."""
    from stadnet_keras.data.synthetic import parse_class_grid

    count = len(parse_class_grid(synth.get("classes", "2x2")))
    return ",".join(str(label) for label in range(1, count + 1))


def plan(
    out,
    *,
    config: str = "demo",
    settings: Sequence[str] = (),
    synth: Mapping[str, object] | None = None,
    data=None,
    data_format: str = "manifest",
    pose_root=None,
    split: str | None = None,
    static: str = "features",
    static_detector=None,
    train_settings: Sequence[str] = (),
    dataset: str = "custom",
    evaluate_options: Sequence[str] = (),
    predict_clip: bool = False,
    progress: bool = True,
) -> list[Step]:
    """The ordered steps of the pipeline in ``out`` (layout: :class:`PipelineLayout`).

    Args:
        out: work folder.
        config: preset or YAML file given to ``prepare``, ``train-static``, ``embed``,
            ``train`` and ``predict``.
        settings: ``key=value`` config overrides; each command gets those of the sections
            it reads (:data:`SECTIONS`; ``train`` gets them all).
        synth: options of ``stadnet synth`` without the dashes (``{"classes": "2x2",
            "videos-per-class": 16}``); the data is then ``OUT/synth``. ``None``: ``data``.
        data: the data set when there is no ``synth``: an IsoGD root or a manifest CSV.
        data_format: how ``prepare`` reads the data, ``"manifest"`` or ``"isogd"`` (the
            synthetic set has both; with ``isogd`` its own JSON is the pose root).
        pose_root: OpenPose JSON root for ``prepare`` (``None``: MediaPipe, or the
            synthetic set's JSON).
        split: ``prepare --split`` (``paper`` or ``official``; ``None``: the default).
        static: the static detector step: ``"features"`` (train on the features file),
            ``"initial"`` (``--epochs 0``: the config's initial weights, untrained top
            layers) or an image folder to train on.
        static_detector: an already trained detector ``.keras``: no static step.
        train_settings: ``--set`` settings for ``train`` only (e.g. epochs of a quick run).
        dataset: ``evaluate --dataset`` (the paper table to compare with).
        evaluate_options: more ``evaluate`` arguments (e.g. ``["--timing-repeats", "5"]``).
        predict_clip: with ``synth``: ``evaluate`` also times the first test clip end to
            end, and a last ``predict`` step renders it with an overlay video showing its
            true and predicted labels. The clip is fixed in advance (the first line of
            the test list), so the overlay shows a typical result, right or wrong.
        progress: progress bars in ``prepare`` and ``embed``.

    Returns:
        The :class:`Step` list, in order.

    Example:
    >>> [step.name for step in plan("runs/x", synth={"classes": "2x2"}, predict_clip=True)]
    ['synth', 'prepare', 'train-static', 'embed', 'train', 'evaluate', 'predict']
    """
    if data_format not in DATA_FORMATS:
        raise ValueError(f"plan: data_format must be one of {', '.join(DATA_FORMATS)}. Received: {data_format!r}")
    if synth is None and data is None:
        raise ValueError("plan: give the synthetic set's options (synth) or a data set (data). Received: neither")
    layout = PipelineLayout(Path(out))
    settings = [str(item) for item in settings]
    steps: list[tuple[str, list[str], Path | None]] = []
    quiet = [] if progress else ["--no-progress"]

    if synth is not None:
        steps.append(("synthetic IsoGD-format set", ["synth", "--out", str(layout.synth), *_options(synth)],
                      layout.synth / "synth.json"))
        if data_format == "isogd":
            source = ["--isogd", str(layout.synth), "--pose-root", str(pose_root or layout.synth / "pose"),
                      "--classes", _synthetic_class_labels(synth)]
        else:
            source = ["--manifest", str(layout.synth / "manifest.csv")]
        source += ["--static-labels", str(layout.synth / "static_labels")]
    else:
        source = ["--isogd", str(data)] if data_format == "isogd" else ["--manifest", str(data)]
        if pose_root:
            source += ["--pose-root", str(pose_root)]
    if split:
        source += ["--split", str(split)]
    steps.append(("prepare: pose -> filter -> depth -> x_dyn + hand crops -> HDF5",
                  ["prepare", *source, "--out", str(layout.features), *quiet, *_config_argv("prepare", config, settings)],
                  layout.features))

    detector = Path(static_detector) if static_detector else layout.static_detector
    if not static_detector:
        static_config = _config_argv("train-static", config, settings)
        if static == "initial":
            steps.append(("static detector from its initial weights (no hand-gesture fine-tuning)",
                          ["train-static", "--out", str(detector.parent), "--epochs", "0", *static_config], detector))
        else:
            data_of_static = str(layout.features) if static == "features" else str(static)
            steps.append(("static hand gesture detector (Inception V3)",
                          ["train-static", data_of_static, "--out", str(detector.parent), *static_config], detector))
    steps.append(("embeddings of every hand crop",
                  ["embed", str(layout.features), "--detector", str(detector), "--out", str(layout.embeddings), *quiet,
                   *_config_argv("embed", config, settings)], layout.embeddings))
    steps.append(("train StaDNet: pre-training on the top classes, transfer, four phases",
                  ["train", "--run", str(layout.run_dir), "--embeddings", str(layout.embeddings),
                   *_config_argv("train", config, [f"data.static_detector={detector}", *settings, *train_settings])],
                  layout.run_dir / "head.keras"))

    evaluate = ["evaluate", "--run", str(layout.run_dir), "--split", "test", "--out", str(layout.evaluation_dir),
                "--dataset", dataset, *evaluate_options]
    clip = clip_pose = None
    if predict_clip and synth is not None:
        from stadnet_keras.data.synthetic import video_path

        clip = layout.synth / video_path("test", 1)
        clip_pose = layout.synth / "pose" / Path(video_path("test", 1)).with_suffix("")
        evaluate += ["--videos", str(clip), "--pose-root", str(clip_pose.parent)]
    steps.append(("evaluate on the held-out test split" + (" (and time one clip end to end)" if clip else ""),
                  evaluate, layout.evaluation_dir / "metrics.json"))
    if clip is not None:
        # the first clip of the test list, fixed before training (never chosen by its result); its
        # true label comes from the synthetic manifest and is drawn next to the prediction
        steps.append(("predict the first held-out test clip end to end, with an overlay video (true and predicted labels)",
                      ["predict", str(clip), "--run", str(layout.run_dir), "--pose-dir", str(clip_pose),
                       "--render", str(layout.overlay), "--output", str(layout.prediction), "--no-static",
                       "--labels-from", str(layout.synth / "manifest.csv"),
                       *_config_argv("predict", config, settings)], layout.prediction))
    return [Step(f"{number}/{len(steps)} {title}", tuple(argv), done)
            for number, (title, argv, done) in enumerate(steps, start=1)]


def _print(text: str) -> None:
    print(text, flush=True)


def run_steps(steps: Sequence[Step], log: Callable[[str], None] = _print, dry_run: bool = False,
              quiet_when_done: bool = False) -> None:
    """Execute a plan: print each command, skip finished steps, run the others in this process.

    Args:
        steps: from :func:`plan`.
        log: where the lines go (default: print, flushed).
        dry_run: print the commands only.
        quiet_when_done: print nothing at all when every step is already done.

    Raises:
        StepFailed: the first step whose command exits non-zero (one line naming it).
    """
    from stadnet_keras.cli import main

    if quiet_when_done and not dry_run and all(step.is_done() for step in steps):
        return
    for step in steps:
        log(f"\n== {step.title}\n$ {step.command}")
        if dry_run:
            continue
        if step.is_done():
            log(f"   (skipped: {step.done} exists)")
            continue
        started = time.perf_counter()
        code = main(list(step.argv))
        if code:
            raise StepFailed(step, code)
        log(f"   ({time.perf_counter() - started:.0f} s)")
