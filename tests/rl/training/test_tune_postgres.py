"""``python -m rl tune --storage postgresql+psycopg://...``: the study in a real PostgreSQL server,
started by this test from the distribution's packages (Debian's ``postgresql``, which ``.ci/run``
installs where it is missing), and two workers sharing it. Skipped, saying why, only where no
server can be started."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from rl.cli import main
from tests.rl.training.test_tune import TINY


def _server_bin(name: str) -> str | None:
    """A PostgreSQL server program: on the PATH, or where Debian's packages put it."""
    found = shutil.which(name)
    if found:
        return found
    versions = sorted(Path("/usr/lib/postgresql").glob("*/bin"), reverse=True)
    return next((str(v / name) for v in versions if (v / name).is_file()), None)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def postgres() -> Iterator[str]:
    """A throwaway PostgreSQL cluster on a free loopback port: its SQLAlchemy URL."""
    pytest.importorskip("psycopg", reason="psycopg is not installed (make venv installs the dev extra)")
    initdb, pg_ctl = _server_bin("initdb"), _server_bin("pg_ctl")
    if initdb is None or pg_ctl is None:
        pytest.skip("no PostgreSQL server programs (initdb, pg_ctl): apt-get install postgresql")
    as_user: list[str] = []
    folder = Path(tempfile.mkdtemp(prefix="armstrike_pg_"))
    if os.geteuid() == 0:  # the server refuses to run as root: as the packages' postgres user
        if shutil.which("runuser") is None:
            pytest.skip("running as root without runuser: cannot start PostgreSQL as another user")
        as_user = ["runuser", "-u", "postgres", "--"]
        folder.chmod(0o755)
        shutil.chown(folder, "postgres", "postgres")
    data, port = folder / "data", _free_port()
    try:
        subprocess.run([*as_user, initdb, "-D", str(data), "-A", "trust", "-U", "armstrike", "--no-sync"],
                       check=True, capture_output=True, timeout=120)
        subprocess.run([*as_user, pg_ctl, "-D", str(data), "-l", str(folder / "log"), "-w", "-t", "60",
                        "-o", f"-p {port} -k {folder} -c listen_addresses=127.0.0.1 -c fsync=off", "start"],
                       check=True, capture_output=True, timeout=120)
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired, OSError) as exc:
        shutil.rmtree(folder, ignore_errors=True)
        pytest.skip(f"PostgreSQL would not start here: {exc}")
    try:
        yield f"postgresql+psycopg://armstrike@127.0.0.1:{port}/postgres"
    finally:
        subprocess.run([*as_user, pg_ctl, "-D", str(data), "-m", "immediate", "stop"], capture_output=True, timeout=60)
        shutil.rmtree(folder, ignore_errors=True)


@pytest.mark.slow
def test_a_study_in_postgresql_is_shared_by_two_workers_and_resumed(postgres: str, tmp_path: Path) -> None:
    import optuna

    out = tmp_path / "study"
    common = ["tune", "--out", str(out), "--storage", postgres, "--study-name", "pg", *TINY]
    assert main([*common, "--n-trials", "2", "--n-workers", "2"]) == 0
    assert main([*common, "--n-trials", "3"]) == 0  # the same study, resumed from the server: one more
    study = optuna.load_study(study_name="pg", storage=postgres)
    done = [t for t in study.trials if t.state.name == "COMPLETE"]
    assert len(done) >= 3 and len({t.number for t in done}) == len(done)
    assert not (out / "study.db").exists()  # nothing went to the default SQLite file
    assert (out / "trials.csv").read_text().count("\n") == len(study.trials) + 1
