import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pytest

from pkpbo.simulation.executor import LostWorkerError, StudyExecutor


def square(x: int) -> int:
    return x * x


def die_once_then_square(x: int, marker: str) -> int:
    r"""Kills its own worker process the first time it runs for ``x`` (a lost worker)."""
    flag = Path(f"{marker}-{x}")
    if not flag.exists():
        flag.touch()
        os.kill(os.getpid(), signal.SIGKILL)
    return x * x


def always_die(x: int) -> int:
    os.kill(os.getpid(), signal.SIGKILL)
    return x


def raise_value_error(x: int) -> int:
    raise ValueError(f"bad input {x}")


def test_map_jobs_yields_every_result_with_its_index():
    with StudyExecutor(workers=2) as study:
        results = dict(study.map_jobs(square, [(k,) for k in range(5)], desc="test", progress=False))
    assert results == {k: k * k for k in range(5)} and study.replaced_pools == 0


def test_a_killed_worker_process_is_replaced_and_its_jobs_run_again(tmp_path):
    with StudyExecutor(workers=2) as study:
        jobs = [(k, str(tmp_path / "ran")) for k in (1, 2, 3)]
        results = dict(study.map_jobs(die_once_then_square, jobs, desc="test", progress=False))
    assert results == {0: 1, 1: 4, 2: 9}
    assert study.replaced_pools >= 1 and study.resubmitted >= 1


def test_a_worker_lost_too_often_stops_with_a_clear_error():
    with StudyExecutor(workers=1, retries=1) as study:
        with pytest.raises(LostWorkerError, match="lost its worker 2 times.*run the same command again"):
            list(study.map_jobs(always_die, [(1,)], desc="test", progress=False))


def test_an_error_of_the_job_itself_is_not_retried():
    with StudyExecutor(workers=1) as study:
        with pytest.raises(ValueError, match="bad input 7"):
            list(study.map_jobs(raise_value_error, [(7,)], desc="test", progress=False))
    assert study.resubmitted == 0


@pytest.mark.parametrize(
    "kwargs, match", [({"workers": 0}, "workers must be >= 1"), ({"retries": -1}, "retries must be >= 0")]
)
def test_bad_executor_arguments_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        StudyExecutor(**kwargs)


def test_a_writer_killed_mid_file_leaves_no_partial_run_file(tmp_path):
    target = tmp_path / "runs" / "pk_pbo-trial0.csv"
    script = textwrap.dedent(f"""
        import os, signal
        from pathlib import Path
        import pandas as pd
        from pkpbo.simulation.experiment import write_atomically

        def dying_to_csv(self, path, **kwargs):
            with open(path, "w") as stream:
                stream.write("method,trial\\npk_")  # half a file, then the worker is killed
                stream.flush()
            os.kill(os.getpid(), signal.SIGKILL)

        pd.DataFrame.to_csv = dying_to_csv
        write_atomically(pd.DataFrame({{"method": ["pk_pbo"], "trial": [0]}}), Path({str(target)!r}))
    """)
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert run.returncode == -signal.SIGKILL, run.stderr
    assert not target.exists()  # a resumed study sees the run as missing and runs it again
    leftovers = list(target.parent.iterdir())
    assert len(leftovers) == 1 and leftovers[0].name.endswith(".tmp")
    from pkpbo.simulation.experiment import write_atomically

    write_atomically(pd.DataFrame({"method": ["pk_pbo"], "trial": [0]}), target)
    assert pd.read_csv(target).method.tolist() == ["pk_pbo"]
