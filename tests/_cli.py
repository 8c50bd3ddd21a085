"""Running the command line from tests: a subprocess, its stderr lines, a killed run."""

import os
import re
import signal
import subprocess
import sys
import time

import elastobif as eb


def run_cli(args, cwd, timeout=300):
    return subprocess.run([sys.executable, "-m", "elastobif", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def stderr_lines(text):
    """Non-blank lines of stderr (a progress line cleared with \\r counts as a line)."""
    return [ln for ln in re.split(r"[\r\n]", text) if ln.strip()]


def _branches_on_disk(path):
    try:
        return len(eb.load(path).branches)
    except eb.ArchiveError:
        return 0


def killed_run(args, out, delay, n_branches=1, timeout=120):
    """Start ``elastobif *args -o out --quiet``, wait until ``out`` exists (and holds
    ``n_branches`` branches), then ``delay`` seconds more, and SIGKILL it. Returns ``out``."""
    cmd = [sys.executable, "-m", "elastobif", *map(str, args), "-o", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, cwd=out.parent, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + timeout
        while not out.exists() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.01)
        assert out.exists(), "the archive never appeared"
        while n_branches > 1 and _branches_on_disk(out) < n_branches and time.monotonic() < deadline \
                and proc.poll() is None:
            time.sleep(0.2)
        time.sleep(delay)
        assert proc.poll() is None, f"the long job ended before it could be killed: {proc.stderr.read()!r}"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    return out


def info_and_heavy_imports(path, cwd):
    """``elastobif info PATH`` run in a new process: ``(completed process, exit code of
    main, the heavy modules it imported among casadi, scipy, matplotlib)``."""
    code = ("import sys\nfrom elastobif.cli import main\nrc = main(['info', sys.argv[1]])\n"
            "print(rc, *sorted(m for m in ('casadi', 'scipy', 'matplotlib') if m in sys.modules))")
    p = subprocess.run([sys.executable, "-c", code, str(path)], cwd=cwd, capture_output=True, text=True, timeout=120)
    last = p.stdout.strip().splitlines()[-1].split() if p.stdout.strip() else ["nan"]
    return p, int(last[0]) if last[0].isdigit() else None, last[1:]
