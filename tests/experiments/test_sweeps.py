"""Dask on a LocalCluster of 2 worker processes: chunked populations and sweeps equal the
serial results bit for bit, a worker killed mid-sweep changes nothing, bad addresses and
sweep files are one line."""

import os
import pickle
import signal
import threading
import time

import numpy as np
import pytest
from pymoo.optimize import minimize

from optimizers import MQEA
from posture_gym.cli import main
from posture_gym.cluster.client import dask_client, n_workers
from posture_gym.control.feasibility import Feasibility
from posture_gym.experiments.checkpoint import Checkpoint
from posture_gym.experiments.sweeps import SweepSpec, run_sweep, run_sweep_task
from posture_gym.tuning.problem import FEASIBLE_WEIGHT_UPPER, PostureProblem

GRID = {"seeds": [1, 2], "algorithms": ["mqea", "nsga2"], "budget": 60, "pop_size": 10}


@pytest.fixture(scope="module")
def client():
    with dask_client(workers=2) as c:
        c.wait_for_workers(2, timeout=60)
        yield c


@pytest.fixture(scope="module")
def serial_sweep():
    return [run_sweep_task(task) for task in SweepSpec.from_mapping(GRID).tasks().values()]


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"feasibility": Feasibility(), "weight_upper": FEASIBLE_WEIGHT_UPPER, "max_iter": 20, "tol": 1e-6}],
    ids=["paper", "feasible"],
)
def test_chunked_evaluation_on_the_cluster_equals_the_serial_run(client, kwargs):
    serial_problem = PostureProblem(horizon=200, **kwargs)
    serial = minimize(serial_problem, MQEA(pop_size=20), ("n_eval", 60), seed=3)
    problem = PostureProblem(horizon=200, executor=client, **kwargs)
    assert problem._chunk_count() == n_workers(client) == 2
    dist = minimize(problem, MQEA(pop_size=20), ("n_eval", 60), seed=3)
    for key in ("X", "F", "fell", "zmp_excursion", *(("G",) if kwargs else ())):
        np.testing.assert_array_equal(dist.pop.get(key), serial.pop.get(key), err_msg=key)
    np.testing.assert_array_equal(dist.opt.get("F"), serial.opt.get("F"))
    assert len(problem.history) == len(serial_problem.history) > 1  # recorded where it runs
    for a, b in zip(problem.history, serial_problem.history, strict=True):
        np.testing.assert_array_equal(a["F"], b["F"])
    restored = pickle.loads(pickle.dumps(problem))  # a checkpoint holds no live client
    assert restored.executor is None and problem.executor is client


def test_chunks_are_put_back_in_order_with_any_executor():
    from concurrent.futures import ThreadPoolExecutor

    X = np.random.default_rng(0).uniform(PostureProblem().xl, PostureProblem().xu, (7, 12))
    alone = PostureProblem(horizon=150).evaluate(X, return_values_of=["F", "peak_torque"])
    with ThreadPoolExecutor(3) as pool:
        chunked = PostureProblem(horizon=150, executor=pool, chunks=3)
        parts = chunked.evaluate(X, return_values_of=["F", "peak_torque"])
    for a, b in zip(parts, alone, strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="chunks must be an integer >= 1"):
        PostureProblem(chunks=0)
    with pytest.raises(ValueError, match="executor must have a submit"):
        PostureProblem(executor="tcp://x:1")


def test_a_sweep_on_the_cluster_equals_the_serial_runs(client, serial_sweep, tmp_path):
    assert len(serial_sweep) == 4
    assert run_sweep(SweepSpec.from_mapping(GRID), client, tmp_path, quiet=True) == serial_sweep
    assert len(list((tmp_path / "tasks").glob("*.pkl"))) == 4


def test_killing_a_worker_mid_sweep_leaves_the_result_unchanged(client, serial_sweep, tmp_path):
    pids = client.run(os.getpid)
    killed: list[int] = []

    def kill_a_busy_worker() -> None:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            busy = [addr for addr, keys in client.processing().items() if keys]
            if busy:
                time.sleep(0.05)  # well inside the task
                os.kill(pids[busy[0]], signal.SIGKILL)
                killed.append(pids[busy[0]])
                return
            time.sleep(0.005)

    killer = threading.Thread(target=kill_a_busy_worker)
    killer.start()
    results = run_sweep(SweepSpec.from_mapping(GRID), client, tmp_path, quiet=True)
    killer.join()
    assert killed, "no worker was busy"
    assert killed[0] not in client.run(os.getpid).values()  # replaced by a new process
    assert results == serial_sweep


def test_a_scheduler_without_workers_is_refused_in_one_line():
    from dask.distributed import LocalCluster

    with LocalCluster(
        n_workers=0, dashboard_address=None, scheduler_kwargs={"dashboard_address": ":0"}
    ) as cl:
        with pytest.raises(ConnectionError, match="has no workers"):
            with dask_client(cl.scheduler_address, timeout=1.0):
                pass


def test_pushes_that_differ_in_the_seventh_digit_stay_two_runs():
    grid = {
        **GRID,
        "pushes": [{"force": 20.0000001}, {"force": 20.0000002}],
        "seeds": [1],
        "algorithms": ["mqea"],
    }
    assert len(SweepSpec.from_mapping(grid).tasks()) == 2
    same = {**grid, "pushes": [{"force": 20}, {"force": 20.0, "duration": 0.5}], "seeds": [1, 1]}
    assert len(SweepSpec.from_mapping(same).tasks()) == 1  # one push, one seed, spelt twice


def test_an_unreachable_scheduler_fails_within_10_s_naming_it(tmp_path, capsys):
    started = time.monotonic()
    argv = ["sweep", "--out", str(tmp_path), "--scheduler", "tcp://127.0.0.1:9", "--quiet"]
    assert main(argv) == 2  # a refused port: at once
    assert time.monotonic() - started < 10
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "tcp://127.0.0.1:9" in err and "cannot reach" in err


@pytest.mark.parametrize(
    "reply", [None, b"HTTP/1.0 200 OK\r\n" * 64, b"\xff" * 64], ids=["silent", "http", "bytes"]
)
def test_a_service_that_is_not_a_scheduler_is_refused_at_the_deadline(reply):
    """A port that accepts and stays silent (or answers in another protocol) must not
    hang the command nor end in a traceback."""
    import socket

    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    done = threading.Event()

    def serve() -> None:
        conn, _ = server.accept()
        with conn:
            if reply is not None:
                conn.sendall(reply)
            done.wait(5)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    started = time.monotonic()
    try:
        with pytest.raises(ConnectionError, match=f"at tcp://127.0.0.1:{port} within 1 s"):
            with dask_client(f"tcp://127.0.0.1:{port}", timeout=1.0):
                pass
        assert time.monotonic() - started < 2.5
    finally:
        done.set()
        thread.join()
        server.close()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("seed = [1]\n", "unknown key 'seed'"),
        ("seeds = []\n", "'seeds' is empty"),
        (
            "seeds = [" + "9" * 401 + "]\n",
            "'seeds' must be at most 4294967295 (2**32 - 1), got one of 401 digits",
        ),
        ("algorithms = ['pso']\n", "'algorithms' has 'pso'"),
        ("readings = ['nope']\n", "'readings' has 'nope'"),
        ("budget = 5\npop_size = 10\n", "'budget' must be an integer >= 10"),
        ("seeds = 3\n", "'seeds' must be a list"),
        ("[[pushes]]\nforce = 'x'\n", "'pushes' entry 0"),
        ("[[pushes]]\nspeed = 3\n", "unknown push option"),
        ("seeds = [1\n", "not valid TOML"),
        ("[[pushes]]\nforce = [10, 30]\n", "'pushes' entry 0: 'force' must be one number"),
        ("[[pushes]]\nforce = true\n", "'force' must be one number"),
        ("[[pushes]]\nimpulse = 0\n", "'pushes' entry 0 is no push"),
        ("[[pushes]]\nkind = 'force'\nmagnitude = 20\n", "unknown push option 'kind'"),
        ("pop_size = 7\n", "'pop_size' 7 does not suit mqea"),
        ("[[pushes]]\nforce = 20\nduration = 0\n", "'pushes' entry 0 is no push"),
        ("[[pushes]]\nforce = 1" + "0" * 400 + "\n", "'force' is too large"),
        ("budget = 100000000\n", "'budget' must be at most"),
    ],
)
def test_a_bad_sweep_file_exits_2_naming_the_key(tmp_path, capsys, text, message):
    file = tmp_path / "sweep.toml"
    file.write_text(text)
    assert main(["sweep", str(file), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and message in err, err
    assert not (tmp_path / "out").exists()  # refused before anything starts


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--scheduler", "localhost:8786"], "scheduler (--scheduler) must look like tcp://HOST:PORT"),
        (["--scheduler", "TCP://h:1"], "scheduler (--scheduler) must look like tcp://HOST:PORT"),
        (["--scheduler", "tcp://u:p@h:1"], "scheduler (--scheduler) must look like tcp://HOST:PORT"),
        (["--scheduler", "tcp://h:0"], "scheduler (--scheduler) must look like tcp://HOST:PORT"),
        (["--scheduler", "tls://h:1"], "scheduler (--scheduler) must look like tcp://HOST:PORT"),
        (["--push", "impulse=8,impulse=9"], "each key once"),
        (["--scheduler", "tcp://h:1", "--workers", "2"], "workers (--workers) size a local cluster"),
        (["--push", "force=twenty"], "a push must be key=value pairs"),
        (["--workers", "0"], "--workers must be an integer >= 1"),
    ],
)
def test_bad_cluster_flags_exit_2_in_one_line(tmp_path, capsys, argv, message):
    try:
        code = main(["sweep", "--out", str(tmp_path), *argv])
    except SystemExit as exit_info:
        code = exit_info.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and message in err, err


def test_the_sweep_command_keeps_runs_resumes_and_refuses_to_overwrite(tmp_path, capsys):
    file = tmp_path / "grid.toml"
    file.write_text("seeds = [4]\nalgorithms = ['random']\nbudget = 20\npop_size = 10\n")
    file.write_text(file.read_text() + "[[pushes]]\nimpulse = 8.0\n")
    argv = ["sweep", str(file), "--out", str(tmp_path / "out"), "--seeds", "4", "5", "--workers", "1"]
    argv.append("--quiet")
    threads = os.environ.get("NUMBA_NUM_THREADS")
    assert main(argv) == 0
    # the local cluster's worker settings do not leak into this process (they broke the
    # next numba compilation of a resumed reproduce)
    assert os.environ.get("NUMBA_NUM_THREADS") == threads
    table = (tmp_path / "out" / "sweep.md").read_text()
    assert "| paper | impulse 8 N s | random | 5 |" in table
    kept = sorted((tmp_path / "out" / "tasks").glob("*.pkl"))
    assert len(kept) == 2
    capsys.readouterr()
    assert main(argv) == 2 and "--force starts afresh" in capsys.readouterr().err
    kept[0].write_bytes(kept[0].read_bytes()[:50])  # a run pickle cut short by a crash
    assert main([*argv, "--resume"]) == 2
    err = capsys.readouterr().err
    assert kept[0].name in err and "does not load" in err and len(kept[0].read_bytes()) == 50
    # the way out keeps the good run: dropping --resume is refused, --force deletes it
    assert (
        err.count("\n") == 1
        and "delete it and run again with --resume; the other finished run is kept" in err
    )
    kept[0].unlink()
    assert main([*argv, "--resume"]) == 0  # recomputes only the missing run
    assert (tmp_path / "out" / "sweep.md").read_text() == table


def test_a_grid_file_with_a_byte_order_mark_reads(tmp_path):
    from posture_gym.experiments.sweeps import read_sweep_file

    file = tmp_path / "grid.toml"
    file.write_bytes("\ufeffseeds = [1, 2]\n# \u00e9\n".encode())
    assert read_sweep_file(file) == {"seeds": [1, 2]}


def test_kept_runs_that_do_not_fit_are_named_with_the_way_out(tmp_path):
    from posture_gym.experiments.sweeps import kept_runs, task_file

    spec = SweepSpec(seeds=(1, 2, 3), budget=20, pop_size=10)
    files = [tmp_path / "tasks" / task_file(task) for task in spec.tasks().values()]
    kept_runs(spec, tmp_path)  # makes the folder
    for file in files[:2]:
        file.write_bytes(b"cut short")
    with pytest.raises(ValueError) as info:
        kept_runs(spec, tmp_path, resume=True)
    assert str(info.value).startswith(f"{files[0]} does not load (")
    assert str(info.value).endswith(
        f" (and 1 more such file in {tmp_path / 'tasks'}): delete them and run again with --resume; "
        "no other run had finished"
    )
    for file in files[:2]:
        file.unlink()
    tasks = list(spec.tasks().values())
    Checkpoint(files[2], tasks[2]).save({"task": tasks[2]})  # hand-made: no finished run
    with pytest.raises(ValueError, match="lacks 'evaluations', 'front'"):
        kept_runs(spec, tmp_path, resume=True)


def test_pushes_that_read_alike_are_told_apart_in_the_report():
    from posture_gym.experiments.sweeps import push_labels
    from posture_gym.push import PushSpec

    close = [PushSpec.impulse(1.0000001), PushSpec.impulse(1.0000002), PushSpec.impulse(8.0)]
    labels = push_labels(close)
    assert len(set(labels.values())) == 3 and labels[close[2]] == "impulse 8 N s"


def test_a_readings_search_on_the_cluster_equals_the_serial_one(client, tmp_path):
    from posture_gym.experiments.execution import Execution
    from posture_gym.experiments.reading_search import SearchSpec, search

    spec = SearchSpec(readings=3, samples=4, finalists=1, budget=10, pop_size=10, built_in=False)
    serial = search(spec, Execution(out=tmp_path / "serial", quiet=True), client=None)
    on_cluster = search(spec, Execution(out=tmp_path / "cluster", quiet=True), client=client)
    assert on_cluster.to_dict() == serial.to_dict()


def test_posture_gym_readings_runs_against_an_existing_scheduler(client, tmp_path):
    import json

    from posture_gym.experiments.execution import Execution
    from posture_gym.experiments.reading_search import SearchSpec, search

    search_file = tmp_path / "search.toml"
    search_file.write_text(
        "readings = 2\nsamples = 4\nfinalists = 1\nbudget = 10\npop_size = 10\nbuilt_in = false\n"
    )
    out = tmp_path / "out"
    argv = [
        "readings",
        str(search_file),
        "--out",
        str(out),
        "--scheduler",
        client.scheduler.address,
        "--quiet",
    ]
    assert main(argv) == 0
    spec = SearchSpec(readings=2, samples=4, finalists=1, budget=10, pop_size=10, built_in=False)
    serial = search(spec, Execution(out=tmp_path / "serial", quiet=True), client=None)
    assert json.loads((out / "readings.json").read_text()) == json.loads(json.dumps(serial.to_dict()))
