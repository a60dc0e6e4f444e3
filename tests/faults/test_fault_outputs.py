"""Cases 5-7 and 13 of issue 14: outputs published whole, never overwritten by surprise,
checked before any work; requests that cannot fit the machine refused up front."""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import pytest
from conftest import snapshot

from selfnav import atomic, resources
from selfnav.model.spec import ModelSpec
from selfnav.model.store import save_model


def _full_disk_after(monkeypatch, nbytes: int) -> None:
    """Make every file write past its first ``nbytes`` fail as a full disk does."""
    real = Path.write_bytes

    def write_bytes(self: Path, data: bytes) -> int:
        real(self, data[:nbytes])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(Path, "write_bytes", write_bytes)


def test_a_full_disk_leaves_the_previous_results_as_they_were(tmp_path, monkeypatch):
    results = tmp_path / "results.json"
    atomic.write_json(results, {"rows": list(range(2000))})
    before = results.read_bytes()
    _full_disk_after(monkeypatch, 1024)
    with pytest.raises(OSError, match=f"cannot write {results}: No space left"):
        atomic.write_json(results, {"rows": list(range(3000))})
    assert results.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json"]


def test_steps_log_lines_land_whole_or_not_at_all(tmp_path, monkeypatch):
    log = tmp_path / "steps.log"
    atomic.append_line(log, "first")
    before = log.read_bytes()
    real = os.write
    monkeypatch.setattr(os, "write", lambda fd, data: real(fd, data[:5]))  # a short write
    with pytest.raises(OSError, match="short write"):
        atomic.append_line(log, "second line that does not fit")
    monkeypatch.setattr(os, "write", real)
    assert log.read_bytes() == before
    with log.open("ab") as handle:  # a killed writer's half line
        handle.write(b"half")
    atomic.append_line(log, "third")
    assert log.read_text().splitlines() == ["first", "half", "third"]


def _fake_model(directory: Path) -> Path:
    import numpy as np

    spec = ModelSpec()
    tensors = {k: np.zeros(s, np.float32) for k, s in spec.tensor_shapes().items()}
    tensors.update(
        {
            k: np.ones(s, np.float32)
            for k, s in spec.tensor_shapes().items()
            if k.endswith("running_var")
        }
    )
    return save_model(directory, spec, tensors)


def test_train_refuses_to_replace_a_model_or_write_into_data(job, tmp_path, refused):
    model = _fake_model(tmp_path / "model")
    before = snapshot(model)
    line = refused("train", job, "--image", "2x67", "--out", model)
    assert "holds a model; pass --force" in line
    assert snapshot(model) == before
    line = refused("train", job, "--image", "2x67", "--out", job)
    assert "inside the records directory" in line
    (tmp_path / "afile").write_text("x")
    assert "is a file" in refused("train", job, "--image", "2x67", "--out", tmp_path / "afile")


def test_train_force_replaces_a_model_only_once_the_new_one_is_whole(
    job, tmp_path, cli, monkeypatch
):
    pytest.importorskip("torch")
    from selfnav.model import training

    model = _fake_model(tmp_path / "model")
    before = snapshot(model)
    args = [
        "train",
        job,
        "--image",
        "2x67",
        "--profile",
        "quick",
        "--epochs",
        "1",
        "--per-decision",
        "40",
        "--quiet",
        "--out",
        model,
        "--force",
    ]
    real = training.write_curves_csv

    def disk_full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(training, "write_curves_csv", disk_full)  # after the weights
    rc, _, err = cli(*args)
    assert rc == 2 and "No space left" in err
    assert snapshot(model) == before
    monkeypatch.setattr(training, "write_curves_csv", real)
    rc, _, err = cli(*args)
    assert rc == 0, err
    assert json.loads((model / "model.json").read_text())["training"]["set"]["images"] > 0
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_export_images_refuses_a_fill_the_disk_cannot_hold(job, tmp_path, refused):
    line = refused("export-images", job, "--out", tmp_path / "png", "--fill", 100_000_000)
    assert "export-images" in line and ("on disk" in line or "files" in line)
    assert not (tmp_path / "png").exists()


def test_a_failed_export_leaves_nothing_to_block_the_rerun(job, tmp_path, monkeypatch, cli):
    from selfnav.cli import export_images

    calls = {"n": 0}
    real = export_images._save

    def failing(folder, name, image):
        calls["n"] += 1
        if calls["n"] == 500:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(folder, name, image)

    monkeypatch.setattr(export_images, "_save", failing)
    rc, _, _ = cli("export-images", job, "--out", tmp_path / "png")
    assert rc == 2 and not (tmp_path / "png").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["data"]
    monkeypatch.setattr(export_images, "_save", real)
    rc, out, _ = cli("export-images", job, "--out", tmp_path / "png")
    assert rc == 0 and json.loads(out)["images"] == 3000


def test_collect_refuses_a_job_the_disk_cannot_hold(tmp_path, refused):
    line = refused("collect", "--good", 10**12, "--out", tmp_path / "big", "--quiet")
    assert "--good 1,000,000,000,000 needs about" in line and "on disk" in line
    assert not (tmp_path / "big").exists()


def test_collect_refuses_chunks_that_cannot_fit_in_memory(tmp_path, refused):
    good = 10_000_000  # fits the disk (about 12 GB), not in memory as one chunk
    line = refused(
        "collect", "--good", good, "--chunk-good", good, "--out", tmp_path / "big", "--quiet"
    )
    assert f"--chunk-good {good:,} on 1 worker(s) needs about" in line and "of memory" in line
    assert not (tmp_path / "big").exists()


def test_train_refuses_a_training_set_that_cannot_fit_in_memory(job, tmp_path, refused):
    pytest.importorskip("torch")
    line = refused(
        "train", job, "--image", "2x67", "--per-decision", 10**10, "--out", tmp_path / "m"
    )
    assert "--per-decision 10,000,000,000" in line and "of memory" in line


def test_workers_are_capped_at_a_multiple_of_the_cpus(tmp_path, cli):
    workers, note = resources.cap_workers(1000)
    assert workers == resources.WORKERS_PER_CPU * (os.cpu_count() or 1)
    assert "capped" in note
    assert resources.cap_workers(1) == (1, None)
    rc, _, err = cli(
        "collect",
        "--good",
        200,
        "--chunk-good",
        100,
        "--workers",
        1000,
        "--out",
        tmp_path / "d",
        "--quiet",
    )
    assert rc == 0 and "--workers 1000 capped" in err


@pytest.mark.parametrize(
    "argv, expect",
    [
        (
            ["evaluate", "greedy", "--decisions", "5", "--seeds", "1", "--out", "{file}"],
            "is a file",
        ),
        (["evaluate", "greedy", "--out", "{file}/sub"], "is under the file"),
        (["collect", "--good", "10", "--out", "{file}"], "is a file"),
        (["reproduce", "--profile", "quick", "--out", "{file}"], "is a file"),
        (["world", "--out", "{dir}"], "is a directory"),
    ],
)
def test_output_paths_are_checked_before_any_work(tmp_path, refused, monkeypatch, argv, expect):
    from selfnav.evaluation import protocol

    monkeypatch.setattr(protocol, "evaluate", lambda *a, **k: pytest.fail("work started"))
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    args = [a.format(file=tmp_path / "afile", dir=tmp_path / "adir") for a in argv]
    assert expect in refused(*args)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir", "afile"]


def test_an_empty_out_is_refused_in_one_line(capsys):
    from selfnav.cli import main

    with pytest.raises(SystemExit) as stop:
        main(["collect", "--good", "10", "--out", ""])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and len(err.strip().splitlines()) == 1
    assert "--out: expected a path" in err


def test_a_failed_collect_leaves_no_manifest_behind(tmp_path, refused, cli):
    out = tmp_path / "d"
    assert "seed must be at most 9223372036854775807" in refused(
        "collect", "--good", "100", "--seed", str(2**64), "--out", out, "--quiet"
    )
    assert "good must be at most" in refused(
        "collect", "--good", str(2**64), "--out", out, "--quiet"
    )
    assert not out.exists()
    # A job that fails in its first chunk (no confirmed decision in its budget).
    line = refused("collect", "--good", "5", "--horizon", "900", "--out", out, "--quiet")
    assert "chunk 0: only 0 good decisions" in line and "--horizon 900" in line
    assert not out.exists()
    rc, _, _ = cli("collect", "--good", "100", "--seed", "5", "--out", out, "--quiet")
    assert rc == 0


def test_an_output_bias_beyond_the_table_is_refused(tmp_path, refused):
    model = _fake_model(tmp_path / "model")
    line = refused(
        "evaluate",
        model,
        "--output-bias",
        "5",
        "--decisions",
        "5",
        "--seeds",
        "1",
        "--out",
        tmp_path / "eval",
    )
    assert "output_bias must be a number in 0..0.5" in line
    assert not (tmp_path / "eval").exists()
