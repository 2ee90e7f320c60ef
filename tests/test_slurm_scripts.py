"""tools/slurm without a cluster: the scripts' and manifests' `stadnet` command lines parse with the real parser
(shards 1-based), the merge job's gate, and the Kubernetes manifests against the Kubernetes API schema.

The Slurm recipe on a real (local) Slurm cluster: tests/cluster/test_slurm.py.
"""

import os
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from stadnet_keras.cli import command_parser

SLURM = Path(__file__).resolve().parents[1] / "tools" / "slurm"
MANIFESTS = SLURM / "k8s"
#: The Kubernetes API the manifests are validated against (kubernetes-validate's bundled schemas, offline):
#: backoffLimitPerIndex is GA since 1.33 (beta, on by default, since 1.29; absent before 1.28).
KUBERNETES_VERSION = "1.33"


def _run(script: Path, tmp_path: Path, shell: str = "bash", **environment) -> subprocess.CompletedProcess:
    """The script run by ``shell``, a shell function standing in for `stadnet` (it records its arguments in ``argv``)."""
    if shutil.which(shell) is None:
        pytest.skip(f"no {shell} on this machine")
    capture = tmp_path / "argv"
    capture.unlink(missing_ok=True)
    wrapper = f'stadnet() {{ printf "%s\\0" "$@" > "{capture}"; }}\n. "{script}"\n'
    env = dict(os.environ, OUT_DIR=str(tmp_path / "out"), **environment)
    return subprocess.run([shell, "-c", wrapper], env=env, cwd=tmp_path, timeout=30, capture_output=True, text=True)


def _stadnet_argv(script: Path, tmp_path: Path, shell: str = "bash", **environment) -> list[str]:
    """The arguments the script passes to `stadnet`, as ``shell`` expands them."""
    result = _run(script, tmp_path, shell, **environment)
    assert result.returncode == 0, result.stderr
    return (tmp_path / "argv").read_bytes().decode().split("\0")[:-1]


def test_prepare_array_task_parses_as_the_shard_of_its_index(tmp_path):
    argv = _stadnet_argv(SLURM / "prepare_isogd.sbatch", tmp_path, SLURM_ARRAY_TASK_ID="0", SLURM_ARRAY_TASK_COUNT="8",
                         EMBED="/models/static_detector.keras")
    assert argv[0] == "prepare"
    parser, _module = command_parser("prepare")
    args = parser.parse_args(argv[1:])
    assert args.shard == "1/8" and args.workers == "auto" and args.embed == "/models/static_detector.keras"
    assert args.config == "chalearn" and args.isogd == "/data/IsoGD" and args.pose_root is None and args.allow_failures
    assert (tmp_path / "out" / "features.shard-1-of-8.exit").read_text() == "0\n"  # what the merge checks
    last = _stadnet_argv(SLURM / "prepare_isogd.sbatch", tmp_path, SLURM_ARRAY_TASK_ID="7", SLURM_ARRAY_TASK_COUNT="8")
    assert parser.parse_args(last[1:]).shard == "8/8" and "--embed" not in last
    # one task resubmitted (`sbatch --array=1`: an array of 1) is still shard 2 of SHARDS
    again = _stadnet_argv(SLURM / "prepare_isogd.sbatch", tmp_path, SLURM_ARRAY_TASK_ID="1", SLURM_ARRAY_TASK_COUNT="1",
                          SHARDS="8", WORKERS="1", ALLOW_FAILURES="no")
    args = parser.parse_args(again[1:])
    assert args.shard == "2/8" and args.workers == 1 and not args.allow_failures
    beyond = _run(SLURM / "prepare_isogd.sbatch", tmp_path, SLURM_ARRAY_TASK_ID="8", SHARDS="8")
    assert beyond.returncode == 2 and "outside shards 1..8" in beyond.stderr and not (tmp_path / "argv").exists()


def test_merge_job_merges_only_when_every_shard_wrote_exit_status_0(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    for index, status in ((1, "0"), (2, "1"), (3, "0")):
        (out / f"features.shard-{index}-of-4.exit").write_text(f"{status}\n")
    refused = _run(SLURM / "merge_isogd.sbatch", tmp_path, SHARDS="4", PREPARE_JOB="77")
    assert refused.returncode == 1 and not (tmp_path / "argv").exists()
    assert refused.stderr.splitlines() == [
        "merge_isogd: refused, nothing merged: shards 2/4 (exit 1); 4/4 (no exit status: not run, still running or "
        "killed) did not succeed (logs: stadnet-prepare-77_<task>.out); resubmit them with TASKS=1,3 "
        "tools/slurm/submit_isogd.sh 4. Received: exit statuses 0 1 0 none"]
    for index in (2, 4):
        (out / f"features.shard-{index}-of-4.exit").write_text("0\n")
    argv = _stadnet_argv(SLURM / "merge_isogd.sbatch", tmp_path, SHARDS="4")
    assert argv[0] == "merge"
    parser, _module = command_parser("merge")
    args = parser.parse_args(argv[1:])
    assert args.out == str(out / "features.h5")
    assert args.inputs == [str(out / f"features.shard-{index}-of-4.h5") for index in (1, 2, 3, 4)]


def _manifest(name: str) -> dict:
    return yaml.safe_load((MANIFESTS / name).read_text())


def _pod_command(job: dict, tmp_path: Path, **environment) -> list[str]:
    """The `stadnet` arguments of the Job's container, its ``/bin/sh -c`` script as sh expands it."""
    container = job["spec"]["template"]["spec"]["containers"][0]
    assert container["command"] == ["/bin/sh", "-c"]
    script = tmp_path / "pod.sh"
    script.write_text(container["args"][0] + "\n")
    return _stadnet_argv(script, tmp_path, "sh", **environment)


def test_kubernetes_manifests_validate_against_the_api_schema():
    kubernetes_validate = pytest.importorskip("kubernetes_validate", reason="kubernetes-validate (the dev extra)")
    for path in sorted(MANIFESTS.glob("*.yaml")):
        for document in yaml.safe_load_all(path.read_text()):
            assert kubernetes_validate.validate(document, KUBERNETES_VERSION, strict=True) == KUBERNETES_VERSION
    # what the schema catches: an unknown field (strict), a wrong type, a field newer than the version
    job = _manifest("prepare-job.yaml")
    job["spec"]["completion"] = job["spec"].pop("completions")
    with pytest.raises(kubernetes_validate.ValidationError, match="'completion' was unexpected"):
        kubernetes_validate.validate(job, KUBERNETES_VERSION, strict=True)
    job = _manifest("prepare-job.yaml")
    job["spec"]["parallelism"] = "8"
    with pytest.raises(kubernetes_validate.ValidationError, match="'8' is not of type 'integer'"):
        kubernetes_validate.validate(job, KUBERNETES_VERSION, strict=True)
    with pytest.raises(kubernetes_validate.ValidationError, match="'backoffLimitPerIndex' was unexpected"):
        kubernetes_validate.validate(_manifest("prepare-job.yaml"), "1.27", strict=True)


def test_kubernetes_pods_run_shard_index_plus_one_of_completions_and_merge_those(tmp_path):
    job = _manifest("prepare-job.yaml")
    count = job["spec"]["completions"]
    assert job["spec"]["completionMode"] == "Indexed" and job["spec"]["template"]["spec"]["restartPolicy"] == "Never"
    parser, _module = command_parser("prepare")
    for index in (0, count - 1):
        argv = _pod_command(job, tmp_path, JOB_COMPLETION_INDEX=str(index))
        assert argv[0] == "prepare"
        args = parser.parse_args(argv[1:])
        assert args.shard == f"{index + 1}/{count}" and args.out == "/work/isogd/features.h5"
    argv = _pod_command(_manifest("merge-job.yaml"), tmp_path)
    merge, _module = command_parser("merge")
    args = merge.parse_args(argv[1:])
    assert argv[0] == "merge" and args.out == "/work/isogd/features.h5"
    assert args.inputs == [f"/work/isogd/features.shard-*-of-{count}.h5"]  # the glob, no shard written here
