"""A throwaway single-node SLURM cluster on this machine, for the cluster tests and for trying
bapp's SLURM launcher on a laptop.

    python tests/cluster/slurm_cluster.py up /tmp/slurm [--accounting]   # prints `export SLURM_CONF=...`
    python tests/cluster/slurm_cluster.py down /tmp/slurm

It needs root (the daemons run as root) and Debian's packages ``slurm-wlm`` and ``munge``
(``slurmdbd`` and ``mariadb-server`` for accounting), which :func:`ensure_packages` installs
with apt-get when they are missing. Everything the cluster writes lives in one folder: the
config (``slurm.conf``, pointed at by ``SLURM_CONF``), a fresh random munge key, state, spool,
logs and, with accounting, a MariaDB data folder. The daemons listen on free ports chosen at
start, run in the foreground as children of this process, and :meth:`Cluster.stop` ends them
by PID, with every process that inherited this cluster's ``SLURM_CONF`` (its jobs). A machine
that already has SLURM configured or running is never touched: :func:`refusal` says why.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Optional

PACKAGES = ("slurm-wlm", "munge")
ACCOUNTING_PACKAGES = ("slurmdbd", "mariadb-server")
#: the programs each package set must provide
PROGRAMS = ("slurmctld", "slurmd", "munged", "sinfo", "sbatch", "squeue", "scancel", "scontrol", "sacct")
ACCOUNTING_PROGRAMS = ("slurmdbd", "mariadbd", "mariadb-install-db", "sacctmgr")
SBIN = ("/usr/sbin", "/usr/bin", "/sbin", "/bin")
CLUSTER = "bapptest"
PARTITION = "cpu"


def _which(prog: str) -> Optional[str]:
    return shutil.which(prog, path=os.pathsep.join([os.environ.get("PATH", ""), *SBIN]))


def missing_programs(accounting: bool) -> list[str]:
    progs = PROGRAMS + (ACCOUNTING_PROGRAMS if accounting else ())
    return [p for p in progs if _which(p) is None]


def ensure_packages(accounting: bool, log=print) -> tuple[Optional[str], float]:
    """Install the Debian packages when a program is missing (``apt-get update`` first, once).

    Returns (why they could not be installed or None, seconds spent installing)."""
    if not missing_programs(accounting):
        return None, 0.0
    if os.geteuid() != 0:
        return f"SLURM programs missing ({', '.join(missing_programs(accounting))}) and not root to install them", 0.0
    apt = _which("apt-get")
    if apt is None:
        return f"SLURM programs missing ({', '.join(missing_programs(accounting))}) and no apt-get here", 0.0
    pkgs = PACKAGES + (ACCOUNTING_PACKAGES if accounting else ())
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    t0 = time.monotonic()
    log(f"installing {' '.join(pkgs)} with apt-get")
    for cmd in ([apt, "update", "-qq"], [apt, "install", "-y", "-qq", "--no-install-recommends", *pkgs]):
        p = subprocess.run(cmd, env=env, capture_output=True, text=True)
        if p.returncode != 0:
            tail = (p.stderr or p.stdout).strip().splitlines()[-1:] or ["no output"]
            return f"`{' '.join(cmd[:2])}` failed (exit {p.returncode}: {tail[0]})", time.monotonic() - t0
    still = missing_programs(accounting)
    if still:
        return f"installed {' '.join(pkgs)}, but {', '.join(still)} still missing", time.monotonic() - t0
    return None, time.monotonic() - t0


def refusal() -> Optional[str]:
    """Why this machine's own SLURM must not be touched, or None when it has none."""
    for prog in ("slurmctld", "slurmd", "slurmdbd"):
        for pid in _pids_named(prog):
            env = _environ(pid)
            if not env.get("BAPP_TEST_CLUSTER"):
                return f"a {prog} not started by these tests is running here (pid {pid})"
    for conf in ("/etc/slurm/slurm.conf", "/etc/slurm-llnl/slurm.conf"):
        if Path(conf).exists():
            return f"this machine has a SLURM configuration ({conf})"
    if os.environ.get("SLURM_CONF") and not os.environ.get("BAPP_TEST_CLUSTER"):
        return f"SLURM_CONF is set ({os.environ['SLURM_CONF']}): a cluster is configured here"
    return None


def _pids_named(name: str) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if (d / "comm").read_text().strip() == name:
                    out.append(int(d.name))
            except OSError:
                pass
    return out


def _environ(pid: int) -> dict:
    try:
        raw = Path(f"/proc/{pid}/environ").read_bytes()
    except OSError:
        return {}
    return dict(x.split("=", 1) for x in raw.decode(errors="replace").split("\0") if "=" in x)


def _comm(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/comm").read_text().strip()
    except OSError:
        return ""


def _parent(pid: int) -> int:
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, ValueError, IndexError):
        return 0


def _descendants(roots: list[int]) -> list[int]:
    parents = {int(d.name): _parent(int(d.name)) for d in Path("/proc").iterdir() if d.name.isdigit()}
    out, todo = [], list(roots)
    while todo:
        r = todo.pop()
        kids = [pid for pid, pp in parents.items() if pp == r]
        out += kids
        todo += kids
    return out


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(what: str, ok, timeout: float, proc: Optional[subprocess.Popen] = None, log: Optional[Path] = None):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if ok():
            return
        if proc is not None and proc.poll() is not None:
            break
        time.sleep(0.2)
    tail = log.read_text(errors="replace").strip().splitlines()[-5:] if log and log.exists() else []
    dead = f"; it exited with {proc.returncode}" if proc is not None and proc.poll() is not None else ""
    raise RuntimeError(f"{what} did not come up within {timeout:.0f} s{dead}" + (f"; log: {' | '.join(tail)}" if tail else ""))


class Cluster:
    """One node (this host, 2 CPUs), partition ``cpu``; ``accounting`` adds slurmdbd + MariaDB."""

    def __init__(self, root: Path, accounting: bool = False, cpus: int = 2) -> None:
        self.root = Path(root).resolve()
        self.accounting = accounting
        self.cpus = cpus
        self.host = socket.gethostname().split(".")[0]
        self.conf = self.root / "slurm.conf"
        self.procs: dict[str, subprocess.Popen] = {}
        self.started_in = 0.0

    # ---------------------------------------------------------------- environment
    @property
    def env(self) -> dict:
        """What a process needs to talk to this cluster (and only to it)."""
        return {"SLURM_CONF": str(self.conf), "BAPP_TEST_CLUSTER": str(self.root)}

    def run(self, *cmd: str, check: bool = True, timeout: float = 30) -> subprocess.CompletedProcess:
        p = subprocess.run(list(cmd), env=dict(os.environ, **self.env), capture_output=True, text=True,
                           timeout=timeout)
        if check and p.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)}: exit {p.returncode}: {p.stderr.strip()}")
        return p

    # ---------------------------------------------------------------- config
    def _write_config(self) -> None:
        r = self.root
        for d in ("state", "spool", "log", "munge"):
            (r / d).mkdir(parents=True, exist_ok=True)
        os.chmod(r / "munge", 0o700)
        key = r / "munge" / "munge.key"
        key.write_bytes(secrets.token_bytes(1024))
        os.chmod(key, 0o400)
        self.munge_socket = r / "munge" / "munge.socket"
        self.ports = {k: _free_port() for k in ("slurmctld", "slurmd", "slurmdbd", "mariadb")}
        mem_mb = int(int(next(line.split()[1] for line in open("/proc/meminfo") if line.startswith("MemTotal"))) / 1024)
        acct = (f"AccountingStorageType=accounting_storage/slurmdbd\nAccountingStorageHost={self.host}\n"
                f"AccountingStoragePort={self.ports['slurmdbd']}\nJobAcctGatherType=jobacct_gather/linux\n"
                # the munge socket of the accounting connection (sacct, sacctmgr, slurmctld)
                f"AccountingStoragePass={self.munge_socket}\n"
                if self.accounting else "AccountingStorageType=accounting_storage/none\n")
        self.conf.write_text(f"""\
# a throwaway single-node cluster written by {Path(__file__).name}
ClusterName={CLUSTER}
SlurmctldHost={self.host}
SlurmctldPort={self.ports['slurmctld']}
SlurmdPort={self.ports['slurmd']}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
# cred_expire: also how long SLURM holds a requeued job before it may start again (default 120 s)
AuthInfo=socket={self.munge_socket},cred_expire=10
CredType=cred/munge
StateSaveLocation={r}/state
SlurmdSpoolDir={r}/spool
SlurmctldPidFile={r}/slurmctld.pid
SlurmdPidFile={r}/slurmd.pid
SlurmctldLogFile={r}/log/slurmctld.log
SlurmdLogFile={r}/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SlurmdParameters=config_overrides
MpiDefault=none
ReturnToService=2
# quick reactions for the tests: a lost node is noticed in 10 s, a cancelled job's processes get
# 3 s between SIGTERM and SIGKILL, a job stays known to squeue for 10 s after it ended
SlurmdTimeout=10
KillWait=3
MinJobAge=10
InactiveLimit=0
{acct}NodeName={self.host} CPUs={self.cpus} RealMemory={max(1024, mem_mb - 1024)} State=UNKNOWN
PartitionName={PARTITION} Nodes={self.host} Default=YES MaxTime=INFINITE State=UP
""")
        if self.accounting:
            dbd = r / "slurmdbd.conf"  # next to slurm.conf: where slurmdbd looks for it
            dbd.write_text(f"""\
DbdHost={self.host}
DbdPort={self.ports['slurmdbd']}
SlurmUser=root
AuthType=auth/munge
AuthInfo=socket={self.munge_socket}
StorageType=accounting_storage/mysql
StorageHost=127.0.0.1
StoragePort={self.ports['mariadb']}
StorageUser=root
StorageLoc=slurm_acct_db
PidFile={r}/slurmdbd.pid
LogFile={r}/log/slurmdbd.log
""")
            os.chmod(dbd, 0o600)

    # ---------------------------------------------------------------- daemons
    def _spawn(self, name: str, cmd: list[str]) -> subprocess.Popen:
        out = open(self.root / "log" / f"{name}.out", "ab")
        p = subprocess.Popen(cmd, env=dict(os.environ, **self.env), stdout=out, stderr=subprocess.STDOUT,
                             stdin=subprocess.DEVNULL, start_new_session=True)
        self.procs[name] = p
        (self.root / "pids.json").write_text(json.dumps({k: v.pid for k, v in self.procs.items()}))
        return p

    def start(self) -> "Cluster":
        t0 = time.monotonic()
        self._write_config()
        r = self.root
        p = self._spawn("munged", [_which("munged"), "--foreground", "--force", f"--key-file={r}/munge/munge.key",
                                   f"--socket={self.munge_socket}", f"--pid-file={r}/munge/munged.pid",
                                   f"--log-file={r}/log/munged.log", f"--seed-file={r}/munge/munge.seed"])
        _wait("munged", self.munge_socket.exists, 20, p, r / "log" / "munged.log")
        if self.accounting:
            self._start_accounting()
        p = self._spawn("slurmctld", [_which("slurmctld"), "-D", "-i", "-f", str(self.conf)])
        _wait("slurmctld", lambda: self.run("scontrol", "ping", check=False).returncode == 0, 30, p,
              r / "log" / "slurmctld.log")
        self.start_slurmd()
        self.started_in = time.monotonic() - t0
        return self

    def _start_accounting(self) -> None:
        r = self.root
        db = r / "mariadb"
        p = subprocess.run([_which("mariadb-install-db"), "--no-defaults", f"--datadir={db}", "--user=root",
                            "--auth-root-authentication-method=normal", "--skip-test-db"],
                           capture_output=True, text=True)
        if p.returncode != 0:
            raise RuntimeError(f"mariadb-install-db failed: {p.stderr.strip()[-300:]}")
        port = self.ports["mariadb"]
        p = self._spawn("mariadbd", [_which("mariadbd"), "--no-defaults", f"--datadir={db}", "--user=root",
                                     f"--socket={r}/mariadb.sock", f"--port={port}", "--bind-address=127.0.0.1",
                                     "--skip-grant-tables", "--skip-name-resolve", f"--pid-file={r}/mariadb.pid",
                                     f"--log-error={r}/log/mariadb.log"])

        def listening() -> bool:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
                return True
            except OSError:
                return False

        _wait("mariadbd", listening, 60, p, r / "log" / "mariadb.log")
        p = self._spawn("slurmdbd", [_which("slurmdbd"), "-D"])
        _wait("slurmdbd", lambda: self.run("sacctmgr", "-n", "list", "cluster", check=False).returncode == 0, 60, p,
              r / "log" / "slurmdbd.log")
        self.run("sacctmgr", "-i", "add", "cluster", CLUSTER, check=False)

    def start_slurmd(self, timeout: float = 60) -> None:
        p = self._spawn("slurmd", [_which("slurmd"), "-D", "-f", str(self.conf), "-N", self.host])
        self.wait_idle(timeout, p)

    def node_state(self) -> str:
        p = self.run("sinfo", "-h", "-N", "-n", self.host, "-o", "%T", check=False)
        return p.stdout.strip() if p.returncode == 0 else ""

    def wait_idle(self, timeout: float = 60, proc: Optional[subprocess.Popen] = None) -> None:
        def idle() -> bool:
            state = self.node_state()
            if state.startswith(("down", "drain")):  # e.g. after a stopped slurmd: back in service
                self.run("scontrol", "update", f"nodename={self.host}", "state=resume", check=False)
            return state == "idle"

        _wait("the node (sinfo: idle)", idle, timeout, proc, self.root / "log" / "slurmd.log")

    def stop_slurmd(self, sig: int = signal.SIGKILL) -> None:
        """The node dies: slurmd and every process of its jobs get ``sig`` (as on a power loss)."""
        p = self.procs.pop("slurmd")
        steps = [pid for pid in self._our_pids() if _comm(pid) == "slurmstepd"]
        victims = [p.pid, *steps, *_descendants(steps)]
        for pid in victims:
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        p.wait(timeout=30)

    def jobs(self) -> list[str]:
        """Job ids the cluster still holds (pending, running or ending)."""
        p = self.run("squeue", "-h", "-o", "%i", check=False)
        return p.stdout.split() if p.returncode == 0 else []

    def cancel_all(self, timeout: float = 30) -> None:
        self.run("scancel", "--full", "-u", "root", check=False)
        end = time.monotonic() + timeout
        while self.jobs() and time.monotonic() < end:
            time.sleep(0.3)

    def _daemon_pids(self) -> set[int]:
        return {p.pid for p in self.procs.values()}

    def _our_pids(self) -> list[int]:
        """Processes that inherited this cluster's SLURM_CONF (daemons, slurmstepd, jobs), but not
        this process or its ancestors."""
        mine, pid = set(), os.getpid()
        while pid > 1:
            mine.add(pid)
            try:
                pid = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                break
        out = []
        for d in Path("/proc").iterdir():
            if d.name.isdigit() and int(d.name) not in mine and _environ(int(d.name)).get("BAPP_TEST_CLUSTER") == str(self.root):
                out.append(int(d.name))
        return out

    def stop(self) -> None:
        """Every job cancelled, every daemon and leftover job process ended (by PID)."""
        if "slurmctld" in self.procs and "slurmd" in self.procs:
            try:
                self.cancel_all(timeout=15)
            except Exception:  # noqa: BLE001 - tearing down regardless
                pass
        for name in ("slurmd", "slurmctld", "slurmdbd", "mariadbd", "munged"):
            p = self.procs.pop(name, None)
            if p is None:
                continue
            p.terminate()
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=15)
        for pid in self._our_pids():  # slurmstepd and job processes left behind
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def stop_from_pidfile(root: Path) -> None:
    """``down``: end the daemons a previous ``up`` started (from ROOT/pids.json), by PID."""
    root = Path(root).resolve()
    try:
        pids = json.loads((root / "pids.json").read_text())
    except (OSError, ValueError):
        print(f"no cluster here ({root / 'pids.json'} missing)")
        return
    c = Cluster(root)
    c.run("scancel", "--full", "-u", "root", check=False)
    for name in ("slurmd", "slurmctld", "slurmdbd", "mariadbd", "munged"):
        pid = pids.get(name)
        if pid and _environ(pid).get("BAPP_TEST_CLUSTER") == str(root):
            os.kill(pid, signal.SIGTERM)
            end = time.monotonic() + 15
            while Path(f"/proc/{pid}").exists() and time.monotonic() < end:
                time.sleep(0.1)
    for pid in c._our_pids():
        os.kill(pid, signal.SIGKILL)
    (root / "pids.json").unlink()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("action", choices=["up", "down"])
    ap.add_argument("root", type=Path)
    ap.add_argument("--accounting", action="store_true", help="also slurmdbd + MariaDB (sacct works)")
    a = ap.parse_args(argv)
    if a.action == "down":
        stop_from_pidfile(a.root)
        return 0
    why = refusal()
    if why:
        print(f"not starting a cluster: {why}", file=sys.stderr)
        return 2
    why, secs = ensure_packages(a.accounting, log=lambda m: print(m, file=sys.stderr))
    if why:
        print(f"cannot start a cluster: {why}", file=sys.stderr)
        return 2
    c = Cluster(a.root, a.accounting).start()
    # the daemons were started in their own sessions: they outlive this command until `down`
    print(f"# cluster up in {c.started_in:.1f} s (packages: {secs:.0f} s); stop it with: "
          f"python {sys.argv[0]} down {c.root}", file=sys.stderr)
    print(f"export SLURM_CONF={c.conf} BAPP_TEST_CLUSTER={c.root}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
