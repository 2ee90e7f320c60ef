"""tools/slurm: the sbatch scripts' `stadnet` command lines parse with the real parser, shards 1-based."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

from stadnet_keras.cli import command_parser

SLURM = Path(__file__).resolve().parents[1] / "tools" / "slurm"


def _stadnet_argv(script: Path, tmp_path: Path, **environment) -> list[str]:
    """The arguments the script passes to `stadnet`, as bash expands them (a shell function stands in for it)."""
    if shutil.which("bash") is None:
        pytest.skip("no bash on this machine")
    capture = tmp_path / "argv"
    wrapper = f'stadnet() {{ printf "%s\\0" "$@" > "{capture}"; }}\nsource "{script}"\n'
    env = dict(os.environ, OUT_DIR=str(tmp_path / "out"), **environment)
    subprocess.run(["bash", "-c", wrapper], check=True, env=env, cwd=tmp_path, timeout=30)
    return capture.read_bytes().decode().split("\0")[:-1]


def test_prepare_array_task_parses_as_the_shard_of_its_index(tmp_path):
    argv = _stadnet_argv(SLURM / "prepare_isogd.sbatch", tmp_path, SLURM_ARRAY_TASK_ID="0", SLURM_ARRAY_TASK_COUNT="8",
                         EMBED="/models/static_detector.keras")
    assert argv[0] == "prepare"
    parser, _module = command_parser("prepare")
    args = parser.parse_args(argv[1:])
    assert args.shard == "1/8" and args.workers == "auto" and args.embed == "/models/static_detector.keras"
    assert args.config == "chalearn" and args.isogd == "/data/IsoGD" and args.pose_root is None
    last = _stadnet_argv(SLURM / "prepare_isogd.sbatch", tmp_path, SLURM_ARRAY_TASK_ID="7", SLURM_ARRAY_TASK_COUNT="8")
    assert parser.parse_args(last[1:]).shard == "8/8" and "--embed" not in last


def test_merge_job_parses_and_names_the_shards(tmp_path):
    argv = _stadnet_argv(SLURM / "merge_isogd.sbatch", tmp_path, SHARDS="8")
    assert argv[0] == "merge"
    parser, _module = command_parser("merge")
    args = parser.parse_args(argv[1:])
    assert args.out == str(tmp_path / "out" / "features.h5")
    assert args.inputs == [str(tmp_path / "out" / "features.shard-*-of-8.h5")]  # the glob, no shard written yet
