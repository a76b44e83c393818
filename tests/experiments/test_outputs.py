"""Output files: written atomically (a full disk leaves the earlier file, named in one line),
and an output folder locked against a second posture-gym process writing into it."""

import contextlib
import errno
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

from posture_gym.cli import main
from posture_gym.experiments import outputs
from posture_gym.experiments.folders import LOCK_NAME, output_lock
from posture_gym.experiments.outputs import (
    OutputWriteError,
    atomic_write,
    clean,
    output_set,
    save_figure,
    save_gif,
    write_json,
    write_text,
)

FULL = OSError(errno.ENOSPC, "No space left on device")
TINY = ["--generations", "0", "--pop-size", "10", "--no-readings", "--no-animations", "--dpi", "30"]
TINY += ["--quiet", "--no-feasible", "--no-validate"]  # no cluster, no twin: a few seconds
SWEEP = ["--seeds", "4", "--algorithms", "random", "--budget", "20", "--pop-size", "10", "--quiet"]


def disk_full(*args, **kwargs):
    raise FULL


def snapshot(folder):
    """Every file under ``folder``: relative path -> (content digest, mtime)."""
    return {
        str(p.relative_to(folder)): (hashlib.sha256(p.read_bytes()).hexdigest(), p.stat().st_mtime_ns)
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def leftovers(folder):
    """Temporary files and lock files left under ``folder``."""
    return [
        p.name
        for p in folder.rglob("*")
        if p.name.endswith(".tmp") or ".tmp." in p.name or p.name == LOCK_NAME
    ]


def a_figure():
    fig = Figure(figsize=(2, 1), dpi=30)
    fig.add_subplot().plot([0, 1], [1, 0])
    return fig


# ---------------------------------------------------------------- atomic files
@pytest.mark.parametrize(
    ("name", "write"),
    [
        ("checkpoint.pkl", lambda p: atomic_write(p, b"new")),
        ("table3.md", lambda p: write_text(p, "new\n")),
        ("run.json", lambda p: write_json(p, {"new": 1})),
        ("fig2_front.png", lambda p: save_figure(a_figure(), p)),
        ("anim_knee.gif", lambda p: save_gif([np.zeros((8, 8, 3), np.uint8)] * 2, p, fps=5)),
    ],
    ids=["bytes", "text", "json", "figure", "gif"],
)
def test_a_full_disk_keeps_the_earlier_file_and_says_so(tmp_path, monkeypatch, name, write):
    path = tmp_path / name
    path.write_bytes(b"the earlier, valid file")
    monkeypatch.setattr(os, "fsync", disk_full)
    with pytest.raises(OSError) as info:
        write(path)
    assert isinstance(info.value, OutputWriteError) and info.value.errno == errno.ENOSPC
    assert str(info.value) == (
        f"cannot write {path}: No space left on device; the earlier {path} is intact (nothing was replaced)"
    )
    assert path.read_bytes() == b"the earlier, valid file"
    assert [p.name for p in tmp_path.iterdir()] == [name]  # no temporary file left


def test_a_full_disk_on_a_new_file_says_no_file_was_written(tmp_path, monkeypatch):
    monkeypatch.setattr(os, "replace", disk_full)
    with pytest.raises(
        OSError, match=r"cannot write .*table3\.md: No space left on device; no file was written$"
    ):
        write_text(tmp_path / "table3.md", "| a |\n")
    assert not any(tmp_path.iterdir())


def test_figures_and_gifs_are_written_in_their_extensions_format(tmp_path):
    assert save_figure(a_figure(), tmp_path / "f.png") == tmp_path / "f.png"
    save_figure(a_figure(), tmp_path / "f.pdf")
    save_gif([np.full((8, 8, 3), v, np.uint8) for v in (0, 255)], tmp_path / "a.gif", fps=5)
    with Image.open(tmp_path / "f.png") as png, Image.open(tmp_path / "a.gif") as gif:
        assert png.format == "PNG" and gif.format == "GIF" and gif.n_frames == 2
    assert (tmp_path / "f.pdf").read_bytes().startswith(b"%PDF")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif", "f.pdf", "f.png"]


def test_a_full_disk_is_one_line_naming_the_file_from_the_command(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(os, "fsync", disk_full)
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--seconds", "0.3", "--fps", "10"]) == 2
    err = capsys.readouterr().err.strip()
    gif = out / "demo_zero_torque.gif"
    assert err == (
        f"posture-gym demo: error: cannot write {gif}: No space left on device; "
        "none of this run's outputs was written"
    )
    assert not leftovers(tmp_path)


# ---------------------------------------------------------------- a reproduction's files
@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A tiny reproduction, every file it made, and the files it wrote through os.replace
    (the last step of every atomic write)."""
    out = tmp_path_factory.mktemp("tiny") / "run"
    replaced, real = [], os.replace

    def recording(src, dst, **kwargs):
        replaced.append(os.path.relpath(dst, out))
        return real(src, dst, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(os, "replace", recording)
        assert main(["reproduce", "--out", str(out), *TINY]) == 0
    return out, snapshot(out), replaced


def test_every_file_of_a_reproduction_is_written_atomically(tiny_run):
    out, files, replaced = tiny_run
    assert {"run.json", "table3.md", "fig2_front.png", "trajectories.png", "checkpoint.pkl"} <= set(files)
    assert set(files) <= set(replaced), sorted(set(files) - set(replaced))
    assert not leftovers(out)


@pytest.mark.parametrize("full_at", ["table3.md", "run.json", "trajectories.png"])
def test_a_resume_onto_a_full_disk_keeps_every_earlier_output(
    tiny_run, tmp_path, monkeypatch, capsys, full_at
):
    """The disk fills while the run writes its tables, its record or a figure: no file of
    the earlier run is replaced (not new tables beside old figures), and the one line says so."""
    out = tmp_path / "run"
    shutil.copytree(tiny_run[0], out)
    before = snapshot(out)
    real = outputs._sync

    def full_for(path):
        if Path(path).name.startswith(f".{full_at}."):
            raise FULL
        return real(path)

    monkeypatch.setattr(outputs, "_sync", full_for)
    assert main(["reproduce", "--out", str(out), *TINY, "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        f"posture-gym reproduce: error: cannot write {out / full_at}: No space left on device; "
        f"the earlier outputs in {out} are intact (none was replaced)"
    )
    assert snapshot(out) == before and not leftovers(out)


def test_an_output_set_replaces_its_files_together_or_not_at_all(tmp_path):
    for name in ("a.md", "b.json"):
        (tmp_path / name).write_text("old")
    with pytest.raises(RuntimeError, match="figure"), output_set():
        write_text(tmp_path / "a.md", "new")
        assert (tmp_path / "a.md").read_text() == "old"  # nothing replaced before the set ends
        raise RuntimeError("a figure that cannot be drawn")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.md", "b.json"]  # no temporary left
    assert (tmp_path / "a.md").read_text() == "old"
    with output_set():
        write_text(tmp_path / "a.md", "new")
        with output_set():  # nested: part of the outer set
            write_json(tmp_path / "b.json", {"new": 1})
        assert (tmp_path / "b.json").read_text() == "old"
    assert (tmp_path / "a.md").read_text() == "new" and "new" in (tmp_path / "b.json").read_text()
    write_text(tmp_path / "c.md", "outside a set")  # replaced at once again
    assert (tmp_path / "c.md").read_text() == "outside a set"


def test_a_ctrl_c_among_the_renames_waits_for_the_whole_set(tmp_path, monkeypatch):
    for name in ("a.md", "b.md", "c.md"):
        (tmp_path / name).write_text("old")
    replace = os.replace

    def interrupted_replace(src, dst):  # Ctrl-C as the first file is renamed
        replace(src, dst)
        if Path(dst).name == "a.md":
            signal.raise_signal(signal.SIGINT)

    monkeypatch.setattr(outputs.os, "replace", interrupted_replace)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)  # an xdist worker ignores it
    try:
        with pytest.raises(KeyboardInterrupt), output_set():
            for name in ("a.md", "b.md", "c.md"):
                write_text(tmp_path / name, "new")
    finally:
        signal.signal(signal.SIGINT, previous)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.md", "b.md", "c.md"]  # no temporary left
    assert all((tmp_path / name).read_text() == "new" for name in ("a.md", "b.md", "c.md"))


def test_a_ctrl_c_after_the_block_before_the_renames_leaves_no_temporary(tmp_path, monkeypatch):
    (tmp_path / "a.md").write_text("old")

    @contextlib.contextmanager
    def interrupted_before_deferring():  # a Ctrl-C before the renames' handlers are in place
        raise KeyboardInterrupt
        yield

    monkeypatch.setattr(outputs, "interrupts_deferred", interrupted_before_deferring)
    with pytest.raises(KeyboardInterrupt), output_set(tmp_path, ["*.md"]):
        write_text(tmp_path / "a.md", "new")
        write_text(tmp_path / "b.md", "new")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.md"]  # the old set, no temporary
    assert (tmp_path / "a.md").read_text() == "old"


def test_a_new_run_removes_the_earlier_runs_outputs_it_does_not_write(tiny_run, tmp_path, capsys):
    """A run into a folder of an earlier one with more experiments: the folder holds one run
    (not the earlier feasible tables beside the new record), and its page lists that run."""
    out = tmp_path / "run"
    shutil.copytree(tiny_run[0], out)
    for name in ("table3_feasible.md", "table4_feasible.md", "anim_case_9.gif", "twin_paper_case_9.gif"):
        (out / name).write_text("an earlier run's")
    (out / "notes.md").write_text("mine")
    assert main(["reproduce", "--out", str(out), *TINY, "--force"]) == 0
    names = {p.name for p in out.iterdir()}
    assert (
        not {"table3_feasible.md", "table4_feasible.md", "anim_case_9.gif", "twin_paper_case_9.gif"} & names
    )
    assert {"notes.md", "table3.md", "run.json", "index.html"} <= names  # not a reproduction's: kept
    page = (out / "index.html").read_text(encoding="utf-8")
    assert "table3_feasible.md" not in page and "notes.md" not in page  # only this run's files


def test_an_output_set_replacing_a_pattern_removes_only_what_it_did_not_write(tmp_path):
    for name in ("a.md", "b.md", "c.txt"):
        (tmp_path / name).write_text("old")
    with output_set(tmp_path, ("*.md",)):
        write_text(tmp_path / "a.md", "new")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.md", "c.txt"]
    with pytest.raises(RuntimeError), output_set(tmp_path, ("*.txt",)):
        raise RuntimeError("the run failed: nothing is removed")
    assert (tmp_path / "c.txt").exists()


# ---------------------------------------------------------------- the output folder's lock
def test_a_reproduction_into_a_folder_in_use_is_refused_and_changes_nothing(tiny_run, tmp_path, capsys):
    out = tmp_path / "run"
    shutil.copytree(tiny_run[0], out)
    before = snapshot(out)
    with output_lock(out, "posture-gym reproduce --out elsewhere"):
        held = (out / LOCK_NAME).read_text()
        assert main(["reproduce", "--out", str(out), *TINY, "--resume"]) == 2
        assert (out / LOCK_NAME).read_text() == held  # the holder's file, untouched
    err = capsys.readouterr().err.strip()
    assert err == (
        f"posture-gym reproduce: error: {out} is in use by another posture-gym process (pid {os.getpid()}: "
        "posture-gym reproduce --out elsewhere); wait for it or choose another --out"
    )
    assert snapshot(out) == before and not leftovers(out)  # released: the lock file is gone


def test_a_sweep_into_a_folder_another_process_holds_is_refused_until_it_ends(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", "--out", str(out), *SWEEP, "--workers", "1"]) == 0
    capsys.readouterr()
    before = snapshot(out)
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\nfrom posture_gym.experiments.folders import output_lock\n"
         "with output_lock(sys.argv[1], 'posture-gym sweep --out S'):\n"
         "    print('locked', flush=True)\n    time.sleep(120)\n", str(out)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline() == "locked\n"
        assert main(["sweep", "--out", str(out), *SWEEP, "--resume"]) == 2
        err = capsys.readouterr().err.strip()
        assert err == (
            f"posture-gym sweep: error: {out} is in use by another posture-gym process (pid {holder.pid}: "
            "posture-gym sweep --out S); wait for it or choose another --out"
        )
        assert snapshot(out) == before | {LOCK_NAME: snapshot(out)[LOCK_NAME]}
    finally:
        os.kill(holder.pid, signal.SIGKILL)  # killed: its lock file stays, its lock does not
        holder.wait()
        holder.stdout.close()
    assert (out / LOCK_NAME).exists()
    assert main(["sweep", "--out", str(out), *SWEEP, "--resume"]) == 0  # every run kept: no cluster
    assert "wrote" in capsys.readouterr().err
    assert snapshot(out)["sweep.md"][1] > before["sweep.md"][1] and not leftovers(out)


def test_a_folder_made_for_the_lock_goes_when_the_command_writes_nothing(tmp_path, capsys):
    out = tmp_path / "a" / "b"
    assert main(["sweep", "--out", str(out), "--budget", "7", "--pop-size", "10"]) == 2
    assert "budget" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()
    with output_lock(out) as folder:
        assert folder == out and (out / LOCK_NAME).read_text().startswith(f"{os.getpid()}\n")
        (out / "kept").write_text("x")
    assert [p.name for p in out.iterdir()] == ["kept"]


def test_an_output_set_keeps_what_it_wrote_however_the_paths_are_spelt(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "b.md").write_text("an earlier run's")
    (tmp_path.parent / "outside.md").write_text("not in the folder")
    (tmp_path / "deep").mkdir()
    (tmp_path / "deep" / "z.md").write_text("in a subfolder")
    with output_set(".", ("*.md", "../outside.md", "**/*.md")):  # relative folder, absolute file
        write_text(tmp_path / "a.md", "new")
    assert (tmp_path / "a.md").read_text() == "new" and not (tmp_path / "b.md").exists()
    assert (tmp_path.parent / "outside.md").exists() and (tmp_path / "deep" / "z.md").exists()


def test_a_nested_output_set_replaces_in_its_own_folder_too(tmp_path):
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "y.md").write_text("an earlier run's")
    with output_set(tmp_path, ("*.md",)), output_set(sub, ("*.md",)):
        write_text(sub / "x.md", "new")
    assert sorted(p.name for p in sub.iterdir()) == ["x.md"]


def _clean_entry_by_entry(value):
    """The rule ``clean`` keeps, as it read before its fast path: entry by entry."""
    if isinstance(value, (list, tuple)):
        return [_clean_entry_by_entry(v) for v in value]
    if isinstance(value, np.ndarray):
        return _clean_entry_by_entry(value.tolist())
    if isinstance(value, (np.floating, float)):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def test_clean_turns_arrays_of_any_kind_into_json_with_none_for_nan_and_inf():
    rng = np.random.default_rng(4)
    floats = rng.normal(size=(3, 4, 2))
    holed = floats.copy()
    holed[1, 2, 0], holed[0, 0, 1], holed[2, 3, 1] = np.nan, np.inf, -0.0
    cases = [floats, holed, holed.astype(np.float32), holed.astype(np.float16), holed.astype(np.longdouble),
             floats.astype(np.longdouble), rng.integers(-5, 5, (2, 3)), np.array([True, False]),
             np.zeros((0, 3)), np.array(np.nan), np.array(2.5), np.array(["a", "b"])]  # fmt: skip
    for value in cases:
        out = clean(value)
        assert out == _clean_entry_by_entry(value), value.dtype
        assert json.loads(json.dumps(out, allow_nan=False)) == out
    assert clean(holed)[1][2][0] is None and clean(holed)[0][0][1] is None
    assert str(clean(holed)[2][3][1]) == "-0.0"
    assert type(clean(np.array([1], dtype=np.int64))[0]) is int
