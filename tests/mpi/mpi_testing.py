"""What the mpirun tests share: the mpirun command line (as root, oversubscribed on the build
machines) and a run under a timeout, so that a hang fails the test instead of stalling CTest."""
import os
import signal
import subprocess
import sys


def mpirun_prefix(ranks):
    return ["mpirun", "--allow-run-as-root", "--oversubscribe", "-np", str(ranks)]


def run(cmd, timeout):
    """`cmd` with one OpenMP thread per process (R ranks on R cores); exits the test with a FAIL
    line after `timeout` seconds, having stopped the run: SIGTERM to mpirun (which passes it to
    its ranks), then SIGKILL to its process group. A SIGKILL of mpirun alone (what
    subprocess.run's timeout sends) leaves its ranks running."""
    env = dict(os.environ, OMP_NUM_THREADS="1", OMP_WAIT_POLICY="passive")
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                         start_new_session=True)
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.terminate()
        try:
            p.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            pass
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        try:
            p.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            pass
        sys.exit(f"FAIL: timed out after {timeout} s (a hang): {' '.join(cmd)}")
    return subprocess.CompletedProcess(cmd, p.returncode, out, err)
