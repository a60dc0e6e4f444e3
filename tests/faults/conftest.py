"""Fixtures of the fault-injection suite: one small collection job, copied before each
test damages it, and a way to run the command line and read its one error line."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from selfnav.cli import main
from selfnav.collection import CollectConfig, collect
from selfnav.sim.world import World

#: The job every test starts from: 4 shards of 750 good records.
JOB = CollectConfig(good=3000, chunk_good=750, seed=0)


@pytest.fixture(scope="session")
def pristine_job(tmp_path_factory) -> Path:
    """A finished collection job (never modified: tests copy it)."""
    out = tmp_path_factory.mktemp("job") / "data"
    collect(World.generate(seed=0), JOB, out)
    return out


@pytest.fixture
def job(pristine_job, tmp_path) -> Path:
    """A private copy of the job, for a test to damage."""
    return Path(shutil.copytree(pristine_job, tmp_path / "data"))


def snapshot(directory: Path) -> dict[str, bytes]:
    """Every file under ``directory`` and its bytes (to prove nothing written changed)."""
    return {
        str(p.relative_to(directory)): p.read_bytes()
        for p in sorted(directory.rglob("*"))
        if p.is_file()
    }


@pytest.fixture
def cli(capsys) -> Callable[..., tuple[int, str, str]]:
    """``cli(*args) -> (status, stdout, stderr)`` of ``selfnav ARGS``."""

    def run(*args: object) -> tuple[int, str, str]:
        capsys.readouterr()
        rc = main([str(a) for a in args])
        out, err = capsys.readouterr()
        return rc, out, err

    return run


@pytest.fixture
def refused(cli) -> Callable[..., str]:
    """``refused(*args)``: the command exits 2 with exactly one stderr line; returns it."""

    def run(*args: object) -> str:
        rc, _, err = cli(*args)
        lines = err.strip().splitlines()
        assert rc == 2, (rc, err)
        assert len(lines) == 1, err
        return lines[0]

    return run
