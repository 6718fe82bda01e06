#!/usr/bin/env python3
"""scripts/slurm/sweep.sbatch on a real single-node Slurm, started by this test, against a local
`rkhs sweep` of the same config (docs/cli.md, "Sweeps on Slurm").

Usage: slurm_sweep_test.py RKHS_BINARY SOURCE_DIR

As root: a munge key and munged (socket, pid and log in a temporary folder), then slurmctld and
slurmd from a generated slurm.conf (one node, this host, with its cores; state and spool in the
temporary folder; free ports), waits for the node to be idle, and then
  1. `sbatch --wait --array=0-3` the script on tests/slurm/tiny_sweep.toml (4 runs), with a
     config path and a results folder holding spaces, quotes and `$`, and a `--set` with a quote
     and a space passed through;
  2. compares with `rkhs sweep` of the same config into another folder: the same run folders,
     the same config.toml, metrics.csv equal apart from the timing columns (*_seconds),
     summary.json equal apart from the timings (*seconds*, steps_per_second, finished_at);
  3. resumes: two run folders removed, the array resubmitted: exactly those two runs again, the
     other two untouched;
  4. a sparse array (--array=1,3) without RKHS_SHARDS is refused by the script.
The daemons are stopped by their pids afterwards, also on failure. Exits 77 (CTest's
SKIP_RETURN_CODE) with a SKIP message when not root, when a Slurm or munge program is missing,
or when the daemons cannot start here (a container without the privileges they need).
"""
import csv
import ctypes
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

TOTAL_TIMEOUT = 240  # seconds for the whole test: below CTest's TIMEOUT, so cleanup always runs
STEP_TIMEOUT = 120   # seconds per command (sbatch --wait, the local sweep)
START_TIMEOUT = 45   # seconds for the daemons to come up and the node to be idle
PROGRAMS = ["munged", "slurmctld", "slurmd", "sbatch", "sinfo", "scancel"]
# The daemons live in /usr/sbin, which a non-login PATH may lack.
SEARCH_PATH = os.pathsep.join([os.environ.get("PATH", ""), "/usr/sbin", "/sbin"])
BIN = {p: shutil.which(p, path=SEARCH_PATH) for p in PROGRAMS + ["mungekey"]}
# A config path and a results folder no shell may split or expand.
ODD = "dir with 'quotes' \"and\" $HOME `x`"
SETS = ["--set", "training.max_iterations=2", "--set", "experiment.name='slurm tiny'"]
EXPERIMENT = "slurm tiny"


class Skip(Exception):
    pass


class Timeout(Exception):
    pass


def skip(message):
    print(f"SKIP: {message}")
    sys.exit(77)


def die_with_parent():
    # The daemons run in the foreground as our children; if this test is killed they get SIGTERM.
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def free_ports(count):
    socks = []
    for _ in range(count):
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        socks.append(s)
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


def tail(path, lines=15):
    try:
        with open(path, errors="replace") as f:
            return "".join(f.readlines()[-lines:])
    except OSError as e:
        return f"({e})"


def wait_for(predicate, timeout, step=0.25):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(step)
    return predicate()


class Cluster:
    def __init__(self, tmp):
        self.tmp = tmp
        self.procs = []  # (name, Popen), started in this order, stopped in reverse
        self.munge_dir = os.path.join(tmp, "munge")
        self.socket = os.path.join(self.munge_dir, "munge.socket")
        self.conf = os.path.join(tmp, "slurm.conf")
        self.env = dict(os.environ, SLURM_CONF=self.conf)
        for key in [k for k in self.env if k.startswith(("SLURM_", "SBATCH_", "SALLOC_"))]:
            if key != "SLURM_CONF":
                del self.env[key]

    def spawn(self, name, cmd, log):
        out = open(log, "ab")
        p = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                             env=self.env, preexec_fn=die_with_parent)
        out.close()
        self.procs.append((name, p))
        return p

    def start_munge(self):
        os.makedirs(self.munge_dir, mode=0o755)
        os.chmod(self.munge_dir, 0o755)  # munged: the socket's folder must be searchable by all
        key = os.path.join(self.munge_dir, "munge.key")
        if BIN["mungekey"]:
            r = subprocess.run([BIN["mungekey"], "--create", "--keyfile", key, "--bits", "1024"],
                               capture_output=True, text=True, timeout=30)
            if r.returncode != 0:
                raise Skip(f"mungekey failed: {r.stderr.strip()}")
        else:
            with open(os.open(key, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600), "wb") as f:
                f.write(os.urandom(128))
        os.chmod(key, 0o600)
        log = os.path.join(self.munge_dir, "munged.log")
        p = self.spawn("munged", [BIN["munged"], "--foreground", "--force", "--socket", self.socket,
                                  "--key-file", key,
                                  "--pid-file", os.path.join(self.munge_dir, "munged.pid"),
                                  "--seed-file", os.path.join(self.munge_dir, "munged.seed"),
                                  "--log-file", log], os.path.join(self.munge_dir, "stdout.log"))
        if not wait_for(lambda: os.path.exists(self.socket) or p.poll() is not None, 15) \
                or p.poll() is not None:
            raise Skip("munged did not start: "
                       + tail(os.path.join(self.munge_dir, "stdout.log")) + tail(log))

    def write_conf(self):
        host = socket.gethostname().split(".")[0]
        cpus = os.cpu_count() or 1
        ctld_port, slurmd_port = free_ports(2)
        for d in ("state", "spool", "logs"):
            os.makedirs(os.path.join(self.tmp, d))
        t = self.tmp
        lines = [
            "ClusterName=rkhstest",
            f"SlurmctldHost={host}(127.0.0.1)",
            "SlurmUser=root",
            "SlurmdUser=root",
            f"SlurmctldPort={ctld_port}",
            f"SlurmdPort={slurmd_port}",
            "AuthType=auth/munge",
            "CredType=cred/munge",
            f"AuthInfo=socket={self.socket}",
            f"StateSaveLocation={t}/state",
            f"SlurmdSpoolDir={t}/spool",
            f"SlurmctldPidFile={t}/slurmctld.pid",
            f"SlurmdPidFile={t}/slurmd.pid",
            f"SlurmctldLogFile={t}/slurmctld.log",
            f"SlurmdLogFile={t}/slurmd.log",
            "SlurmctldDebug=info",
            "SlurmdDebug=info",
            "ProctrackType=proctrack/linuxproc",
            "TaskPlugin=task/none",
            "SelectType=select/cons_tres",
            "SelectTypeParameters=CR_CPU",
            "SchedulerType=sched/backfill",
            "MpiDefault=none",
            "JobAcctGatherType=jobacct_gather/none",
            "AccountingStorageType=accounting_storage/none",
            "JobCompType=jobcomp/none",
            "ReturnToService=2",
            "SlurmdParameters=config_overrides",
            "MailProg=/bin/true",
            "SlurmdTimeout=60",
            "InactiveLimit=0",
            "KillWait=5",
            f"NodeName={host} NodeAddr=127.0.0.1 CPUs={cpus} State=UNKNOWN",
            f"PartitionName=test Nodes={host} Default=YES MaxTime=INFINITE State=UP",
        ]
        with open(self.conf, "w") as f:
            f.write("\n".join(lines) + "\n")
        self.host = host

    def start_slurm(self):
        self.write_conf()
        t = self.tmp
        ctld = self.spawn("slurmctld", [BIN["slurmctld"], "-D", "-i", "-f", self.conf],
                          os.path.join(t, "slurmctld.stdout"))
        slurmd = self.spawn("slurmd", [BIN["slurmd"], "-D", "-f", self.conf],
                            os.path.join(t, "slurmd.stdout"))

        def idle():
            for name, p in (("slurmctld", ctld), ("slurmd", slurmd)):
                if p.poll() is not None:
                    raise Skip(f"{name} exited with {p.returncode}: "
                               + tail(os.path.join(t, f"{name}.stdout"))
                               + tail(os.path.join(t, f"{name}.log")))
            r = subprocess.run([BIN["sinfo"], "-h", "-N", "-o", "%N %t"], capture_output=True,
                               text=True, timeout=15, env=self.env)
            return r.returncode == 0 and f"{self.host} idle" in r.stdout

        if not wait_for(idle, START_TIMEOUT, 0.5):
            r = subprocess.run([BIN["sinfo"], "-N", "-l"], capture_output=True, text=True,
                               timeout=15, env=self.env)
            raise Skip(f"the node did not become idle within {START_TIMEOUT} s: {r.stdout}"
                       f"{r.stderr}\nslurmctld.log:\n{tail(os.path.join(t, 'slurmctld.log'))}"
                       f"slurmd.log:\n{tail(os.path.join(t, 'slurmd.log'))}")

    def stop(self):
        if any(name == "slurmctld" and p.poll() is None for name, p in self.procs):
            subprocess.run([BIN["scancel"], "--user=root"], capture_output=True, timeout=15,
                           env=self.env)
        for name, p in reversed(self.procs):
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(timeout=15)


def sbatch(cluster, script, array, args, extra_env=None):
    env = dict(cluster.env, **(extra_env or {}))
    logs = os.path.join(cluster.tmp, "logs")
    cmd = [BIN["sbatch"], "--wait", "--parsable", f"--array={array}", "--cpus-per-task=1",
           f"--output={logs}/%A_%a.out", f"--chdir={cluster.tmp}", script] + args
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=STEP_TIMEOUT, env=env)
    except subprocess.TimeoutExpired:
        raise Timeout(f"sbatch --wait did not return within {STEP_TIMEOUT} s")
    job = r.stdout.strip().split(";")[0].splitlines()[-1] if r.stdout.strip() else "?"
    outputs = {}
    for name in sorted(os.listdir(logs)):
        if name.startswith(f"{job}_"):
            with open(os.path.join(logs, name), errors="replace") as f:
                outputs[name] = f.read()
    return r, outputs


def run_folders(results):
    root = os.path.join(results, EXPERIMENT)
    return sorted(d for d in os.listdir(root) if not d.startswith("."))


def is_timing(key):
    return "seconds" in key or key in ("steps_per_second", "finished_at")


def masked(value):
    if isinstance(value, dict):
        return {k: ("<timing>" if is_timing(k) else masked(v)) for k, v in value.items()}
    if isinstance(value, list):
        return [masked(v) for v in value]
    return value


def read_metrics(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header = rows[0]
    keep = [i for i, name in enumerate(header) if not is_timing(name)]
    timing = [header[i] for i in range(len(header)) if i not in keep]
    return header, timing, [[row[i] for i in keep] for row in rows[1:]]


def compare(slurm_results, local_results):
    failures = []
    a, b = run_folders(slurm_results), run_folders(local_results)
    if a != b or len(a) != 4:
        return [f"run folders differ: slurm {a}, local {b} (expected 4 runs)"]
    timing_columns = None
    for run in a:
        pa = os.path.join(slurm_results, EXPERIMENT, run)
        pb = os.path.join(local_results, EXPERIMENT, run)
        if sorted(os.listdir(pa)) != sorted(os.listdir(pb)):
            failures.append(f"{run}: files {sorted(os.listdir(pa))} vs {sorted(os.listdir(pb))}")
        with open(os.path.join(pa, "config.toml")) as f, open(os.path.join(pb, "config.toml")) as g:
            if f.read() != g.read():
                failures.append(f"{run}: config.toml differs")
        ha, ta, ma = read_metrics(os.path.join(pa, "metrics.csv"))
        hb, _, mb = read_metrics(os.path.join(pb, "metrics.csv"))
        timing_columns = ta
        if ha != hb:
            failures.append(f"{run}: metrics.csv header differs")
        elif ma != mb:
            failures.append(f"{run}: metrics.csv differs outside the timing columns {ta}")
        elif not ma:
            failures.append(f"{run}: metrics.csv has no rows")
        with open(os.path.join(pa, "summary.json")) as f:
            sa = json.load(f)
        with open(os.path.join(pb, "summary.json")) as f:
            sb = json.load(f)
        if sa.get("status") != "complete":
            failures.append(f"{run}: summary status {sa.get('status')!r}")
        if masked(sa) != masked(sb):
            keys = sorted(k for k in set(sa) | set(sb) if masked(sa.get(k)) != masked(sb.get(k))
                          and not is_timing(k))
            failures.append(f"{run}: summary.json differs outside the timings: {keys}")
    print(f"compared {len(a)} run folders: config.toml, metrics.csv (timing columns ignored: "
          f"{timing_columns}), summary.json (timings ignored)")
    return failures


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    rkhs, source = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
    missing = [p for p in PROGRAMS if BIN[p] is None]
    if missing:
        skip(f"Slurm/munge not installed (missing {' '.join(missing)}): apt-get install "
             "slurm-wlm munge, or RKHS_SETUP_SLURM=1 scripts/setup.sh")
    if os.geteuid() != 0:
        skip("the test starts munged, slurmctld and slurmd as root; run it as root")
    script = os.path.join(source, "scripts", "slurm", "sweep.sbatch")
    config_src = os.path.join(source, "tests", "slurm", "tiny_sweep.toml")

    def on_alarm(signum, frame):
        raise Timeout(f"the test took more than {TOTAL_TIMEOUT} s")

    signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(TOTAL_TIMEOUT)
    start = time.monotonic()
    tmp = tempfile.mkdtemp(prefix="rkhs-slurm-")
    os.chmod(tmp, 0o755)
    cluster = Cluster(tmp)
    failures = []
    keep_tmp = False
    try:
        try:
            cluster.start_munge()
            cluster.start_slurm()
        except Skip as e:
            cluster.stop()
            skip(f"the Slurm daemons cannot start here: {e}")
        print(f"slurm up in {time.monotonic() - start:.1f} s: node {cluster.host}, "
              f"{os.cpu_count()} CPUs, conf {cluster.conf}")

        odd = os.path.join(tmp, ODD)
        os.makedirs(odd)
        config = os.path.join(odd, "tiny sweep.toml")
        shutil.copyfile(config_src, config)
        slurm_results = os.path.join(odd, "results slurm")
        local_results = os.path.join(tmp, "results local")
        env = {"RKHS_BIN": rkhs, "RKHS_RESULTS": slurm_results, "OMP_WAIT_POLICY": "passive"}

        # 1. the array job
        t0 = time.monotonic()
        r, logs = sbatch(cluster, script, "0-3", [config] + SETS, env)
        print(f"sbatch --array=0-3: exit {r.returncode} in {time.monotonic() - t0:.1f} s, "
              f"{len(logs)} task logs")
        if r.returncode != 0 or len(logs) != 4:
            failures.append(f"sbatch --wait exited {r.returncode} ({r.stderr.strip()}), "
                            f"{len(logs)} task logs")
        for name, text in logs.items():
            task = name.rsplit("_", 1)[1].split(".")[0]
            if f"shard {task}/4 " not in text or "1 completed, 0 skipped" not in text:
                failures.append(f"task log {name}: not shard {task}/4 with 1 run completed:\n"
                                + text)

        # 2. the local sweep, and the comparison
        cmd = [rkhs, "sweep", config, "--results", local_results, "--jobs", "2", "--no-progress"]
        local = subprocess.run(cmd + SETS, capture_output=True, text=True, timeout=STEP_TIMEOUT,
                               env=dict(cluster.env, OMP_WAIT_POLICY="passive"))
        if local.returncode != 0:
            failures.append(f"local sweep exited {local.returncode}: {local.stderr}")
        if not failures:
            failures += compare(slurm_results, local_results)

        # 3. resume: two run folders gone, the same submission again
        if not failures:
            runs = run_folders(slurm_results)
            root = os.path.join(slurm_results, EXPERIMENT)
            kept = {run: os.stat(os.path.join(root, run, "summary.json")).st_mtime_ns
                    for run in runs[2:]}
            for run in runs[:2]:
                shutil.rmtree(os.path.join(root, run))
            r, logs = sbatch(cluster, script, "0-3", [config] + SETS, env)
            completed = sum(text.count(" complete final_mean_return=") for text in logs.values())
            print(f"resubmitted with {runs[:2]} removed: exit {r.returncode}, "
                  f"{completed} runs redone")
            if r.returncode != 0 or completed != 2:
                failures.append(f"resume: exit {r.returncode}, {completed} runs redone (expected "
                                f"2):\n" + "\n".join(logs.values()))
            for run, mtime in kept.items():
                if os.stat(os.path.join(root, run, "summary.json")).st_mtime_ns != mtime:
                    failures.append(f"resume: complete run {run} was run again")
            if not failures:
                failures += compare(slurm_results, local_results)

        # 4. a sparse array is refused without RKHS_SHARDS
        r, logs = sbatch(cluster, script, "1,3", [config] + SETS, env)
        refused = sum("set RKHS_SHARDS=N" in text for text in logs.values())
        print(f"sbatch --array=1,3 without RKHS_SHARDS: exit {r.returncode}, "
              f"refused in {refused}/{len(logs)} tasks")
        if r.returncode == 0 or len(logs) != 2 or refused != 2:
            failures.append("a sparse array without RKHS_SHARDS was not refused:\n"
                            + "\n".join(logs.values()))
    except Timeout as e:
        failures.append(str(e))
    finally:
        signal.alarm(0)
        cluster.stop()
        if failures:
            keep_tmp = True
            for name in ("slurmctld.log", "slurmd.log"):
                print(f"--- {name} (tail)\n{tail(os.path.join(tmp, name))}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    elapsed = time.monotonic() - start
    if failures:
        print("FAIL:\n" + "\n".join(failures) + f"\n(files kept in {tmp})")
        return 1
    print(f"OK: Slurm array sweep equals the local sweep; resume and refusal checked "
          f"({elapsed:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
