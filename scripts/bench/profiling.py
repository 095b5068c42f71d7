"""Measurement 6: profiles with py-spy (cProfile if py-spy is missing), reduced to tables.

py-spy samples a running interpreter from outside, so it profiles the real processes:
a filter-step loop, the ``rta sim`` command line, the daemon under load (attached by
pid) and both processes of a lockstep loopback (``--subprocesses``). It writes the
collapsed-stack ("raw") format, one ``frame;frame;... count`` line per stack, which
speedscope.app and flamegraph.pl open directly; :func:`reduce_collapsed` turns it into
shares of samples per function (inclusive: the function is on the stack; self: it is
the innermost Python frame, so time inside a C extension counts to its Python caller)
and per source file (self). Samples taken while modules are imported (interpreter
start-up) are counted apart, so the shares describe the steady state.
"""

import os
import pstats
import re
import shutil
import subprocess
import sys
from collections import Counter, defaultdict
from pathlib import Path

__all__ = [
    "pyspy_path",
    "record_command",
    "record_pid",
    "reduce_collapsed",
    "reduce_cprofile",
]

RATE_HZ = 250
TOP = 12
_PROCESS = re.compile(r'process \d+:"(?P<command>(?:[^"\\]|\\.)*)"(?:;|$)')
#: Processes with fewer samples than this (launchers, waiting parents) are left out.
MIN_PROCESS_SAMPLES = 30


def pyspy_path() -> str | None:
    """The py-spy executable next to this interpreter or on PATH, or None."""
    local = Path(sys.executable).with_name("py-spy")
    if local.exists():
        return str(local)
    return shutil.which("py-spy")


def _base(pyspy: str, out: Path, extra: list[str]) -> list[str]:
    return [
        pyspy,
        "record",
        "--format",
        "raw",
        "--function",
        "--rate",
        str(RATE_HZ),
        "--output",
        str(out),
        *extra,
    ]


def record_command(cmd: list[str], out: Path, subprocesses: bool = False) -> dict:
    """Run ``cmd`` under py-spy; returns the reduced profile (or an ``error``)."""
    pyspy = pyspy_path()
    if pyspy is None:
        return {"error": "py-spy not installed"}
    extra = ["--subprocesses"] if subprocesses else []
    proc = subprocess.run(
        [*_base(pyspy, out, extra), "--", *cmd], capture_output=True, text=True, timeout=900
    )
    if proc.returncode != 0 or not out.exists():
        return {"error": f"py-spy exited {proc.returncode}: {proc.stderr[-500:]}"}
    return reduce_collapsed(out)


class PidRecording:
    """A py-spy process attached to ``pid``; :meth:`wait` then :meth:`result`."""

    def __init__(self, pid: int, seconds: float, out: Path) -> None:
        self.out = out
        pyspy = pyspy_path()
        self.error = None if pyspy else "py-spy not installed"
        self.proc = None
        if pyspy:
            cmd = _base(pyspy, out, ["--pid", str(pid), "--duration", str(max(1, round(seconds)))])
            cmd.append("--nonblocking")
            self.proc = subprocess.Popen(
                cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
            )

    def wait(self) -> None:
        """Wait for py-spy to finish writing."""
        if self.proc is not None:
            _, err = self.proc.communicate(timeout=120)
            if self.proc.returncode != 0:
                self.error = f"py-spy exited {self.proc.returncode}: {err[-500:]}"

    def result(self) -> dict:
        """The reduced profile, or an ``error``."""
        if self.error or not self.out.exists():
            return {"error": self.error or "py-spy wrote nothing"}
        return reduce_collapsed(self.out)


def record_pid(pid: int, seconds: float, out: Path) -> PidRecording:
    """Start py-spy on a running process for ``seconds``."""
    return PidRecording(pid, seconds, out)


def _function(frame: str) -> tuple[str, str]:
    """``name (file:line)`` to (label, file)."""
    name, _, where = frame.rpartition(" (")
    if not name:
        return frame, ""
    where = where.rstrip(")")
    file = where.rsplit(":", 1)[0]
    return f"{name} ({where})", file


def _area(file: str) -> str:
    parts = Path(file).parts
    if not parts:
        return "?"
    if parts[0] in ("rta", "mavio", "fixedwing", "sim_autopilot", "bench"):
        return file
    if parts[0].startswith("<"):
        return "interpreter internals"
    return parts[0] if len(parts) > 1 else file


def reduce_collapsed(path: Path, top: int = TOP) -> dict:
    """Shares of samples per function and per file, per process when there are several."""
    per_process: dict[str, list[tuple[list[str], int]]] = defaultdict(list)
    for line in Path(path).read_text().splitlines():
        stack, _, count = line.rpartition(" ")
        if not stack or not count.isdigit():
            continue
        process = "main"
        while True:  # --subprocesses: 'process PID:"command line";' frames first
            m = _PROCESS.match(stack)
            if m is None:
                break
            process, stack = m["command"], stack[m.end() :]
        frames = stack.split(";") if stack else []
        per_process[_short(process)].append((frames, int(count)))
    out = {"file": str(path), "processes": {}}
    for process, stacks in per_process.items():
        reduced = _reduce(stacks, top)
        if reduced["samples"] >= MIN_PROCESS_SAMPLES or len(per_process) == 1:
            out["processes"][process] = reduced
    return out


def _short(cmdline: str) -> str:
    words = cmdline.split()
    if len(words) > 2 and words[1] == "-m":
        return " ".join(words[2:4])
    if len(words) > 1:
        return " ".join([Path(words[1]).name, *words[2:3]])
    return cmdline


def _start_up(frames: list[str]) -> bool:
    """Import-time stacks, and a process's first samples before it runs Python code."""
    if not frames:
        return True
    return any("<frozen importlib" in f or f.startswith("_find_and_load") for f in frames)


def _reduce(stacks: list[tuple[list[str], int]], top: int) -> dict:
    """Shares of the steady-state samples; import-time stacks are counted apart."""
    all_samples = sum(c for _, c in stacks)
    start_up = sum(c for frames, c in stacks if _start_up(frames))
    stacks = [(frames, c) for frames, c in stacks if not _start_up(frames)]
    total = max(sum(c for _, c in stacks), 1)
    inclusive: Counter[str] = Counter()
    own: Counter[str] = Counter()
    files: Counter[str] = Counter()
    for frames, count in stacks:
        seen = set()
        for frame in frames:
            label, _ = _function(frame)
            if label not in seen:
                seen.add(label)
                inclusive[label] += count
        if frames:
            label, file = _function(frames[-1])
            own[label] += count
            files[_area(file)] += count

    def table(counter: Counter[str], skip_wrappers: bool) -> list[dict]:
        ranked = [(label, n / total) for label, n in counter.most_common()]
        if skip_wrappers:  # main(), run() ...: keep only the innermost frame above 90 %
            wrappers = [r for r in ranked if r[1] >= 0.9]
            ranked = wrappers[-1:] + [r for r in ranked if r[1] < 0.9]
        return [{"function": label, "share": share} for label, share in ranked[:top]]

    return {
        "samples": total,
        "start_up_samples": start_up,
        "start_up_share": start_up / all_samples if all_samples else 0.0,
        "inclusive": table(inclusive, True),
        "self": table(own, False),
        "self_by_file": [{"file": f, "share": n / total} for f, n in files.most_common(top)],
    }


def reduce_cprofile(path: Path, top: int = TOP) -> dict:
    """The same tables from a cProfile dump (tottime as self, cumtime as inclusive)."""
    stats = pstats.Stats(str(path))
    entries = stats.stats  # type: ignore[attr-defined]
    total = sum(v[2] for v in entries.values()) or 1.0

    def label(key: tuple) -> str:
        file, line, name = key
        return f"{name} ({os.path.relpath(file) if file.startswith('/') else file}:{line})"

    own = sorted(entries.items(), key=lambda kv: kv[1][2], reverse=True)[:top]
    cum = sorted(entries.items(), key=lambda kv: kv[1][3], reverse=True)
    inclusive = [
        {"function": label(k), "share": v[3] / total} for k, v in cum if v[3] / total < 0.985
    ][:top]
    return {
        "processes": {
            "main": {
                "samples": None,
                "inclusive": inclusive,
                "self": [{"function": label(k), "share": v[2] / total} for k, v in own],
                "self_by_file": [],
            }
        },
        "file": str(path),
        "profiler": "cProfile",
    }
