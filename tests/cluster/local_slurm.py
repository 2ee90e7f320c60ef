"""A one-node Slurm cluster on this machine, for tests: munged, slurmctld and slurmd on loopback.

Everything lives in one temporary folder (the generated munge key and socket, ``slurm.conf``,
state, spool and logs); the daemons run in the foreground as children of the test process
and are stopped, and the folder removed, by :meth:`LocalSlurm.stop` — also when a test
failed. Client commands (``sbatch``, ``squeue``, ``scontrol``, ``scancel``) reach this
cluster through ``SLURM_CONF`` in :attr:`LocalSlurm.environment`, never the machine's own
``/etc/slurm``. Needs Debian's ``slurm-wlm`` and ``munge`` (22.05 on bookworm) and root
(``SlurmUser=root``: slurmd starts the jobs as their owner).

No cgroups in a container: ``ProctrackType=proctrack/linuxproc`` (processes tracked by
their parent chain) and ``TaskPlugin=task/none`` (no CPU binding, no memory limit);
``select/cons_tres`` with ``CR_CPU`` hands out the node's CPUs one by one; no accounting
database, so job records come from ``scontrol show job`` (kept for ``MinJobAge`` = 1 h).

Example:
    >>> with LocalSlurm(cpus=2) as slurm:                       # doctest: +SKIP
    ...     job = slurm.sbatch("--wrap", "hostname")
    ...     slurm.wait([job])
    ...     slurm.job(job)["JobState"]
    'COMPLETED'
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import tempfile
import time
from pathlib import Path

DAEMONS = ("munged", "slurmctld", "slurmd")
CLIENTS = ("sbatch", "squeue", "scontrol", "scancel")
#: Job states after which a job runs no more (``scontrol show job``'s ``JobState``).
ENDED = {"COMPLETED", "FAILED", "CANCELLED", "TIMEOUT", "NODE_FAIL", "PREEMPTED", "OUT_OF_MEMORY", "BOOT_FAIL",
         "DEADLINE"}


def missing_programs() -> list[str]:
    """The Slurm / munge programs this machine lacks (empty: a cluster can be started)."""
    return [name for name in DAEMONS + CLIENTS
            if shutil.which(name) is None and shutil.which(name, path="/usr/sbin:/sbin") is None]


def _program(name: str) -> str:
    return shutil.which(name) or shutil.which(name, path="/usr/sbin:/sbin") or name


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _memory_mb() -> int:
    return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**20)


class LocalSlurm:
    """A Slurm cluster of one node (``n1``, ``cpus`` CPUs) in a temporary folder.

    Args:
        cpus: CPUs the node declares (at most this machine's).
        kill_wait: seconds between the TERM and the KILL of a cancelled job (``KillWait``).
    """

    def __init__(self, cpus: int = 2, kill_wait: int = 5):
        self.cpus = int(cpus)
        self.kill_wait = int(kill_wait)
        self.root: Path | None = None
        self.processes: dict[str, subprocess.Popen] = {}

    # ------------------------------------------------------------------ start / stop
    def __enter__(self) -> "LocalSlurm":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def environment(self) -> dict:
        """This process's environment with ``SLURM_CONF`` pointing at this cluster."""
        return dict(os.environ, SLURM_CONF=str(self.root / "slurm.conf"))

    def start(self, timeout: float = 60.0) -> None:
        """Writes the key and the config, starts the three daemons, waits for the node to be idle."""
        # a short path: the munge socket's must fit in 108 bytes
        self.root = Path(tempfile.mkdtemp(prefix="stadnet-slurm-"))
        try:
            self._start(timeout)
        except BaseException:
            self.stop()
            raise

    def _start(self, timeout: float) -> None:
        root = self.root
        os.chmod(root, 0o755)  # munged wants the socket's folder searchable by all
        for name in ("munge", "state", "spool", "log"):
            (root / name).mkdir(mode=0o755)
        key = root / "munge" / "munge.key"
        key.write_bytes(os.urandom(1024))
        key.chmod(0o600)
        munge_socket = root / "munge" / "socket"
        self._daemon("munged", [_program("munged"), "--foreground", "--force", f"--key-file={key}",
                                f"--socket={munge_socket}", f"--pid-file={root / 'munge' / 'pid'}",
                                f"--log-file={root / 'log' / 'munged.log'}", f"--seed-file={root / 'munge' / 'seed'}"])
        self._wait_for(lambda: munge_socket.exists(), timeout, "munged's socket")
        host = socket.gethostname()
        config = root / "slurm.conf"
        config.write_text("\n".join([
            "ClusterName=stadnettest",
            f"SlurmctldHost={host}(127.0.0.1)",
            f"SlurmctldPort={_free_port()}",
            f"SlurmdPort={_free_port()}",
            "SlurmUser=root",
            "SlurmdUser=root",
            "AuthType=auth/munge",
            "CredType=cred/munge",
            f"AuthInfo=socket={munge_socket}",
            f"StateSaveLocation={root / 'state'}",
            f"SlurmdSpoolDir={root / 'spool'}",
            f"SlurmctldPidFile={root / 'slurmctld.pid'}",
            f"SlurmdPidFile={root / 'slurmd.pid'}",
            f"SlurmctldLogFile={root / 'log' / 'slurmctld.log'}",
            f"SlurmdLogFile={root / 'log' / 'slurmd.log'}",
            "ProctrackType=proctrack/linuxproc",
            "TaskPlugin=task/none",
            "SelectType=select/cons_tres",
            "SelectTypeParameters=CR_CPU",
            "SchedulerType=sched/builtin",
            "JobAcctGatherType=jobacct_gather/none",
            "AccountingStorageType=accounting_storage/none",
            "MpiDefault=none",
            "ReturnToService=2",
            f"KillWait={self.kill_wait}",
            "MinJobAge=3600",
            f"NodeName=n1 NodeHostname={host} NodeAddr=127.0.0.1 CPUs={self.cpus} "
            f"RealMemory={int(_memory_mb() * 0.9)} State=UNKNOWN",
            "PartitionName=test Nodes=n1 Default=YES MaxTime=INFINITE State=UP",
            "",
        ]))
        self._daemon("slurmctld", [_program("slurmctld"), "-D", "-f", str(config)])
        self._daemon("slurmd", [_program("slurmd"), "-D", "-f", str(config), "-N", "n1"])
        self._wait_for(self._node_idle, timeout, "node n1 idle (sinfo)")

    def _daemon(self, name: str, argv: list[str]) -> None:
        log = open(self.root / "log" / f"{name}.stdout", "wb")
        self.processes[name] = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT)  # config: -f
        log.close()

    def _node_idle(self) -> bool:
        result = subprocess.run([_program("scontrol"), "show", "node", "n1"], capture_output=True, text=True,
                                env=self.environment, timeout=30)
        return result.returncode == 0 and "State=IDLE" in result.stdout

    def _wait_for(self, condition, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            for name, process in self.processes.items():
                if process.poll() is not None:
                    raise RuntimeError(f"{name} exited with {process.returncode} while waiting for {what}; "
                                       f"logs:\n{self.logs()}")
            if time.monotonic() > deadline:
                raise TimeoutError(f"no {what} after {timeout:.0f} s; logs:\n{self.logs()}")
            time.sleep(0.2)

    def logs(self, tail: int = 15) -> str:
        """The last ``tail`` lines of each daemon's log (for failure messages)."""
        if self.root is None:
            return ""
        parts = []
        for path in sorted((self.root / "log").glob("*")):
            lines = path.read_text(errors="replace").splitlines()[-tail:]
            parts.append(f"--- {path.name}\n" + "\n".join(lines))
        return "\n".join(parts)

    def stop(self) -> None:
        """Cancels every job, stops the daemons (TERM, then KILL) and removes the folder."""
        try:
            if "slurmctld" in self.processes and self.processes["slurmctld"].poll() is None:
                jobs = self.run("squeue", "-h", "-o", "%A", check=False).stdout.split()
                if jobs:
                    self.run("scancel", *sorted(set(jobs)), check=False)
                    deadline = time.monotonic() + self.kill_wait + 20
                    while self.run("squeue", "-h", "-o", "%A", check=False).stdout.strip():
                        if time.monotonic() > deadline:
                            break
                        time.sleep(0.5)
        finally:
            for name in reversed(DAEMONS):
                process = self.processes.pop(name, None)
                if process is None or process.poll() is not None:
                    continue
                process.terminate()
                try:
                    process.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait(timeout=15)
            if self.root is not None:
                shutil.rmtree(self.root, ignore_errors=True)
                self.root = None

    # ------------------------------------------------------------------ jobs
    def run(self, program: str, *args, check: bool = True, cwd=None, env: dict | None = None,
            timeout: float = 60) -> subprocess.CompletedProcess:
        """A client command (or any program) run against this cluster; ``check`` raises with its output."""
        result = subprocess.run([_program(program), *map(str, args)], capture_output=True, text=True, cwd=cwd,
                                env={**self.environment, **(env or {})}, timeout=timeout)
        if check and result.returncode != 0:
            raise RuntimeError(f"{program} {' '.join(map(str, args))} exited {result.returncode}:\n"
                               f"{result.stdout}{result.stderr}")
        return result

    def jobs(self, job_id) -> list[dict]:
        """``scontrol show job`` of a job (one dict per array task), its ``key=value`` fields."""
        output = self.run("scontrol", "-o", "show", "job", job_id).stdout
        records = []
        for line in output.splitlines():
            fields = {}
            for item in line.split():
                key, _, value = item.partition("=")
                fields[key] = value
            records.append(fields)
        return records

    def wait(self, job_ids, timeout: float = 600.0) -> dict[str, list[dict]]:
        """Waits until every job (array: every task) has ended; ``{job id: scontrol records}``."""
        deadline = time.monotonic() + timeout
        while True:
            records = {str(job): self.jobs(job) for job in job_ids}
            states = [task["JobState"] for tasks in records.values() for task in tasks]
            if all(state in ENDED for state in states):
                return records
            if time.monotonic() > deadline:
                raise TimeoutError(f"jobs {list(job_ids)} not ended after {timeout:.0f} s: {states}; logs:\n"
                                   f"{self.logs()}")
            time.sleep(1.0)
