"""How many cores a command keeps busy over its run: a timeline from ``/proc/stat``.

Runs the command (default: ``posture-gym reproduce`` on its defaults, into a temporary
folder), samples the machine's busy time every ``--interval`` seconds and prints one line
a sample (seconds since the start, a bar, busy cores), with the command's own lines
(progress bars' first and last updates, tables) at the moments they appeared; it exits
with the command's status. It shows
which stages leave a core idle: a diagnosis, not a comparison. Linux only; other
processes' work counts too, so run it on an otherwise quiet machine.

    python benchmarks/cpu_timeline.py [--interval 0.25] [-- posture-gym reproduce --quiet ...]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import threading
import time


def _busy_and_total() -> tuple[int, int]:
    with open("/proc/stat") as stat:
        ticks = [int(t) for t in stat.readline().split()[1:]]
    idle = ticks[3] + ticks[4]  # idle and iowait
    return sum(ticks) - idle, sum(ticks)


def _read_lines(stream, start: float, lines: list[tuple[float, str]]) -> None:
    """The command's output lines (carriage returns too: progress bars) with their times."""
    text = ""
    while char := stream.read(1):
        if char in "\r\n":
            if text.strip():
                lines.append((time.perf_counter() - start, text.strip()))
            text = ""
        else:
            text += char


def _shown(line: str) -> bool:
    """A progress bar's line only where it starts or ends; every other line."""
    bar = re.search(r"\| *(\d+)/(\d+) \[", line)
    return bar is None or bar[1] in ("0", bar[2])


def _timeline(command: list[str], interval: float) -> tuple[list[tuple[float, float]], list, float, int]:
    """The command run to its end: busy-core samples, its output lines, its seconds and
    exit status. Interrupted (Ctrl-C, an error here), the command is stopped too."""
    cores = os.cpu_count() or 1
    start = time.perf_counter()
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        lines: list[tuple[float, str]] = []
        reader = threading.Thread(target=_read_lines, args=(proc.stdout, start, lines), daemon=True)
        reader.start()
        samples, before = [], _busy_and_total()
        while proc.poll() is None:
            time.sleep(interval)
            now = _busy_and_total()
            busy, total = now[0] - before[0], now[1] - before[1]
            samples.append((time.perf_counter() - start, cores * busy / max(total, 1)))
            before = now
        seconds = time.perf_counter() - start
        reader.join(timeout=5)
        return samples, lines, seconds, proc.returncode
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    parser.add_argument("--interval", type=float, default=0.25, help="seconds between samples (0 to 60)")
    parser.add_argument(
        "command",
        nargs="*",
        help="the command to run, after -- (default: posture-gym reproduce on its defaults)",
    )
    args = parser.parse_args()
    if not 0 < args.interval <= 60:
        parser.error(f"--interval must be in (0, 60] seconds, got {args.interval}")
    if not os.path.exists("/proc/stat"):
        parser.error("this script reads /proc/stat (Linux)")
    with tempfile.TemporaryDirectory() as out:
        command = args.command or ["posture-gym", "reproduce", "--out", out]
        try:
            samples, lines, seconds, status = _timeline(command, args.interval)
        except OSError as error:  # not found, not executable
            parser.error(f"cannot run {command[0]!r}: {error.strerror or error}")
    shown = 0
    for t, busy in samples:
        while shown < len(lines) and lines[shown][0] <= t:
            if _shown(lines[shown][1]):
                print(f"        {lines[shown][0]:7.2f} | {lines[shown][1][:100]}")
            shown += 1
        print(f"{t:7.2f} {'#' * round(busy * 20):<{20 * (os.cpu_count() or 1)}} {busy:.2f}")
    for when, line in lines[shown:]:
        if _shown(line):
            print(f"        {when:7.2f} | {line[:100]}")
    print(f"\n{command[0]} exited with {status} after {seconds:.1f} s")
    return status


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:  # the command was stopped with it
        sys.exit(130)
