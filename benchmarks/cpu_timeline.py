"""How many cores a command keeps busy over its run: a timeline from ``/proc/stat``.

Runs the command (default: ``posture-gym reproduce`` on its defaults, into a temporary
folder), samples the machine's busy time every ``--interval`` seconds and prints one line
a sample (seconds since the start, a bar, busy cores), with the command's own lines
(progress bars' first and last updates, tables) at the moments they appeared. It shows
which stages leave a core idle: a diagnosis, not a comparison. Linux only; other
processes' work counts too, so run it on an otherwise quiet machine.

    python benchmarks/cpu_timeline.py [--interval 0.25] [-- posture-gym reproduce --quiet ...]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--interval", type=float, default=0.25, help="seconds between samples")
    parser.add_argument("command", nargs="*", help="the command to run (after --)")
    args = parser.parse_args()
    if not args.interval > 0:
        parser.error("--interval must be positive")
    if not os.path.exists("/proc/stat"):
        parser.error("this script reads /proc/stat (Linux)")
    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as out:
        command = args.command or ["posture-gym", "reproduce", "--out", out]
        start = time.perf_counter()
        proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        lines: list[tuple[float, str]] = []
        reader = threading.Thread(target=_read_lines, args=(proc.stdout, start, lines), daemon=True)
        reader.start()
        samples, before = [], _busy_and_total()
        while proc.poll() is None:
            time.sleep(args.interval)
            now = _busy_and_total()
            busy, total = now[0] - before[0], now[1] - before[1]
            samples.append((time.perf_counter() - start, cores * busy / max(total, 1)))
            before = now
        reader.join(timeout=5)
    shown = 0
    for t, busy in samples:
        while shown < len(lines) and lines[shown][0] <= t:
            if _shown(lines[shown][1]):
                print(f"        {lines[shown][0]:7.2f} | {lines[shown][1][:100]}")
            shown += 1
        print(f"{t:7.2f} {'#' * round(busy * 20):<{20 * cores}} {busy:.2f}")
    for when, line in lines[shown:]:
        if _shown(line):
            print(f"        {when:7.2f} | {line[:100]}")
    print(f"\n{command[0]} exited with {proc.returncode} after {samples[-1][0] if samples else 0:.1f} s")


if __name__ == "__main__":
    main()
