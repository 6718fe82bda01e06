"""What the mpirun tests share: the mpirun command line (as root, oversubscribed on the build
machines) and a run under a timeout, so that a hang fails the test instead of stalling CTest."""
import os
import subprocess
import sys


def mpirun_prefix(ranks):
    return ["mpirun", "--allow-run-as-root", "--oversubscribe", "-np", str(ranks)]


def run(cmd, timeout):
    """`cmd` with one OpenMP thread per process (R ranks on R cores); exits the test with a FAIL
    line after `timeout` seconds."""
    env = dict(os.environ, OMP_NUM_THREADS="1", OMP_WAIT_POLICY="passive")
    try:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        sys.exit(f"FAIL: timed out after {timeout} s (a hang): {' '.join(cmd)}")
