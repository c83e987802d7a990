"""A private single-node SLURM for the tests: munged, slurmctld and slurmd on this machine.

Everything lives in one folder: the munge key and socket, the configuration
(``SLURM_CONF``), the state, spool, logs and pid files, and the ports are free ones, so
nothing of the machine's own SLURM or munge (if any) is used or changed. It needs root (the
daemons switch users and slurmd launches jobs) and Debian's ``slurmctld``, ``slurmd``,
``slurm-client`` and ``munge`` packages (``.ci/run`` installs them); :func:`missing` says why
it cannot start, in one line, for the tests' skip reason.

Run as a script it starts one, prints its ``SLURM_CONF`` and waits for Ctrl-C:
``python tests/ekflow/localslurm.py FOLDER`` (an empty folder, mode 700).
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

DAEMONS = ("munged", "slurmctld", "slurmd")
CLIENTS = ("sbatch", "squeue", "scancel", "scontrol")
# The node's size in the configuration, whatever the machine has (config_overrides):
# two one-core jobs at once.
NODE_CPUS = 2
NODE_MEMORY_MB = 4000


def missing() -> str | None:
    """Why a single-node SLURM cannot be started here, or ``None``."""
    if os.geteuid() != 0:
        return "the single-node SLURM needs root (its daemons switch users and launch jobs)"
    absent = [name for name in (*DAEMONS, *CLIENTS, "munge") if _which(name) is None]
    if absent:
        return (
            f"{', '.join(absent)} not installed; install Debian's slurmctld slurmd slurm-client munge "
            "(.ci/run does: apt-get install)"
        )
    return None


def _which(name: str) -> str | None:
    return shutil.which(name) or shutil.which(name, path="/usr/sbin:/sbin")


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class SingleNode:
    """A running single-node SLURM in ``folder``; :meth:`stop` ends it and every job.

    Parameters
    ----------
    folder
        An empty folder, owned by root and not writable by others (munge checks).
    """

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.conf = self.folder / "slurm.conf"
        self.host = socket.gethostname()
        self.environment = {**os.environ, "SLURM_CONF": str(self.conf)}
        self._pids: list[Path] = []

    def start(self, timeout: float = 30.0) -> "SingleNode":
        """Start munged, slurmctld and slurmd; wait until the node is idle.

        Raises
        ------
        RuntimeError
            A daemon did not start or the node did not come up; the message names the log.
        """
        folder = self.folder
        for name in ("munge", "state", "spool", "log"):
            (folder / name).mkdir(mode=0o700, parents=True, exist_ok=True)
        os.chmod(folder, 0o755)  # slurmd's job steps (root) read the configuration
        key = folder / "munge" / "munge.key"
        key.write_bytes(os.urandom(1024))
        os.chmod(key, 0o400)
        socket_path = folder / "munge" / "munge.socket"
        munged = _which("munged")
        subprocess.run(
            [munged, "--force", f"--socket={socket_path}", f"--key-file={key}", f"--pid-file={folder / 'munge' / 'munged.pid'}",
             f"--log-file={folder / 'log' / 'munged.log'}", f"--seed-file={folder / 'munge' / 'munged.seed'}"],
            check=True, capture_output=True, text=True, timeout=timeout,
        )  # fmt: skip
        self._pids.append(folder / "munge" / "munged.pid")
        self.conf.write_text(self._configuration(socket_path))
        for daemon in ("slurmctld", "slurmd"):
            started = subprocess.run(
                [_which(daemon), "-f", str(self.conf)], env=self.environment, capture_output=True, text=True, timeout=timeout
            )
            if started.returncode:
                raise RuntimeError(f"{daemon} did not start: {' '.join(started.stderr.split())[:200]} (see {folder / 'log'})")
            self._pids.append(folder / f"{daemon}.pid")
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            state = self.run("sinfo", "--noheader", "--format=%T").stdout.strip()
            if state == "idle":
                return self
            time.sleep(0.2)
        raise RuntimeError(f"the SLURM node did not come up (sinfo: {state!r}; see {folder / 'log'})")

    def _configuration(self, socket_path: Path) -> str:
        folder = self.folder
        return "\n".join(
            [
                "ClusterName=ekflow-test",
                f"SlurmctldHost={self.host}",
                "SlurmUser=root",
                "SlurmdUser=root",
                "AuthType=auth/munge",
                "CredType=cred/munge",
                f"AuthInfo=socket={socket_path}",
                f"StateSaveLocation={folder / 'state'}",
                f"SlurmdSpoolDir={folder / 'spool'}",
                f"SlurmctldPidFile={folder / 'slurmctld.pid'}",
                f"SlurmdPidFile={folder / 'slurmd.pid'}",
                f"SlurmctldLogFile={folder / 'log' / 'slurmctld.log'}",
                f"SlurmdLogFile={folder / 'log' / 'slurmd.log'}",
                f"SlurmctldPort={_free_port()}",
                f"SlurmdPort={_free_port()}",
                "ProctrackType=proctrack/linuxproc",
                "TaskPlugin=task/none",
                "JobAcctGatherType=jobacct_gather/none",
                "AccountingStorageType=accounting_storage/none",
                "SelectType=select/cons_tres",
                "SelectTypeParameters=CR_Core",
                "SlurmdParameters=config_overrides",
                "MpiDefault=none",
                "ReturnToService=2",
                "KillWait=2",
                "InactiveLimit=0",
                "SchedulerType=sched/builtin",
                f"NodeName={self.host} CPUs={NODE_CPUS} RealMemory={NODE_MEMORY_MB} State=UNKNOWN",
                f"PartitionName=debug Nodes={self.host} Default=YES MaxTime=INFINITE State=UP",
                "",
            ]
        )

    def run(self, *command: str) -> subprocess.CompletedProcess:
        """A SLURM client command (``squeue``, ``scancel`` ...) against this cluster."""
        return subprocess.run(list(command), env=self.environment, capture_output=True, text=True, timeout=30)

    def jobs(self, folder: Path | None = None) -> dict[str, str]:
        """Every job this cluster knows (submitted from ``folder``), id to state (``RUNNING``, ``TIMEOUT`` ...)."""
        listed = self.run("squeue", "--noheader", "--states", "all", "--format=%i %T %Z").stdout
        jobs = {}
        for line in listed.splitlines():
            job, state, where = line.split(maxsplit=2)
            if folder is None or Path(where) == Path(folder):
                jobs[job] = state
        return jobs

    def stop(self) -> None:
        """Cancel every job, stop the daemons (by their pid files) and wait for them."""
        self.run("scancel", "--full", f"--user={os.getuid()}")
        for pid_file in reversed(self._pids):
            try:
                pid = int(pid_file.read_text().strip())
            except (OSError, ValueError):
                continue
            try:
                os.kill(pid, signal.SIGTERM)
            except ProcessLookupError:
                continue
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:
                try:
                    os.kill(pid, 0)
                except ProcessLookupError:
                    break
                time.sleep(0.1)


if __name__ == "__main__":
    why = missing()
    if why:
        sys.exit(f"localslurm: {why}")
    node = SingleNode(Path(sys.argv[1])).start()
    print(f"SLURM_CONF={node.conf}", flush=True)
    try:
        signal.pause()
    except KeyboardInterrupt:
        pass
    finally:
        node.stop()
