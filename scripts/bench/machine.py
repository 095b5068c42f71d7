"""Where and how a benchmark ran: machine, versions, commit, command."""

import datetime
import os
import platform
import shlex
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

__all__ = [
    "REPO",
    "SCRIPT",
    "machine_info",
    "package_version",
    "command_line",
    "busy_processes",
]

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "scripts" / "bench.py"

_PACKAGES = (
    "numpy",
    "piqp",
    "pymavlink",
    "pymap3d",
    "pydantic",
    "scipy",
    "quadprog",
    "osqp",
    "clarabel",
    "cvxpy",
    "qpsolvers",
    "py-spy",
    "matplotlib",
)


def package_version(name: str) -> str | None:
    """Installed version of a distribution, or None."""
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


#: Files the benchmark writes in ``docs/``: not counted as uncommitted changes.
_REPORT_FILES = ("benchmarks.md", "benchmarks.json", "bench_scaling.png")


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", *args], cwd=REPO, capture_output=True, text=True, timeout=10, check=True
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def _cpu_ticks() -> dict[int, tuple[int, str]]:
    ticks = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        ticks[int(entry.name)] = (int(fields[11]) + int(fields[12]), cmd.strip())
    return ticks


def busy_processes(window_s: float = 0.5, top: int = 5) -> list[dict]:
    """Other processes using CPU right now (not this one or its children): the noise."""
    if not Path("/proc/self/stat").exists():
        return []
    before = _cpu_ticks()
    time.sleep(window_s)
    after = _cpu_ticks()
    hz = os.sysconf("SC_CLK_TCK")
    me = os.getpid()
    busy = []
    for pid, (t1, cmd) in after.items():
        if pid == me or pid not in before:
            continue
        share = (t1 - before[pid][0]) / hz / window_s
        if share >= 0.05:
            busy.append({"pid": pid, "cpu": round(share, 2), "command": cmd[:90] or "?"})
    return sorted(busy, key=lambda b: b["cpu"], reverse=True)[:top]


def command_line() -> str:
    """The exact command that is running, as a shell would take it."""
    return shlex.join([sys.executable, *sys.argv])


def machine_info() -> dict:
    """CPU, cores, OS, Python and package versions, git commit, command, time."""
    # the report's own files change while it runs (the plot, sections saved as they end)
    outputs = [f":(exclude)docs/{name}" for name in _REPORT_FILES]
    status = _git("status", "--porcelain", "--untracked-files=no", "--", ".", *outputs)
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = None
    return {
        "cpu_model": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "cpus_usable": affinity,
        "load_average": [round(v, 2) for v in os.getloadavg()],
        "platform": platform.platform(),
        "python": platform.python_version(),
        "python_implementation": platform.python_implementation(),
        # without cached bytecode every process compiles the project's modules as it starts
        "bytecode_cache": not sys.flags.dont_write_bytecode,
        "packages": {name: package_version(name) for name in _PACKAGES},
        "git_commit": _git("rev-parse", "HEAD"),
        "git_dirty": None if status is None else bool(status),
        "command": command_line(),
        "started_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }
