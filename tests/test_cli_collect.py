"""Smoke tests with tiny budgets: ``selfnav collect``, ``export-images`` and ``stats``."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from selfnav import vocabulary
from selfnav.cli import main
from selfnav.data import records


@pytest.fixture(scope="module")
def world_file(tmp_path_factory, default_world):
    path = tmp_path_factory.mktemp("world") / "world.json"
    default_world.save(path)
    return path


@pytest.fixture(scope="module")
def unsupervised(tmp_path_factory, world_file):
    out = tmp_path_factory.mktemp("data") / "u"
    args = ["collect", "--good", "300", "--chunk-good", "100", "--world", str(world_file)]
    assert main([*args, "--out", str(out), "--seed", "4", "--quiet"]) == 0
    return out


def test_collect_writes_shards_a_manifest_and_a_json_summary(unsupervised, capsys):
    table = records.read_records(unsupervised)
    assert (table.column("label").to_numpy(zero_copy_only=False) == "good").sum() == 300
    manifest = records.read_manifest(unsupervised)
    assert (manifest.mode, manifest.seed, manifest.good, manifest.chunk_good) == (
        "unsupervised",
        4,
        300,
        100,
    )


def test_collect_prints_rates_and_folder_counts(tmp_path, world_file, capsys):
    out = tmp_path / "e"
    args = ["--mode", "expert", "--good", "60", "--world", str(world_file), "--chunk-good", "30"]
    code = main(["collect", *args, "--out", str(out)])
    assert code == 0
    captured = capsys.readouterr()
    report = json.loads(captured.out.strip().splitlines()[-1])
    assert report["good"] == 60 and report["mode"] == "expert"
    assert set(report["folders"]) == set(vocabulary.FOLDERS)
    assert "good/s" in captured.err  # the progress bar
    assert set(records.read_records(out).column("source").to_pylist()) == {"expert"}


def test_resume_of_a_finished_job_changes_nothing(unsupervised, world_file, capsys):
    before = records.read_records(unsupervised)
    args = ["collect", "--good", "300", "--chunk-good", "100", "--world", str(world_file)]
    assert main([*args, "--out", str(unsupervised), "--seed", "4", "--resume", "--quiet"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["resumed_chunks"] == 3
    assert records.read_records(unsupervised).equals(before)


def test_collect_errors_are_one_clear_line(unsupervised, tmp_path, capsys):
    from selfnav import World

    other = tmp_path / "other.json"
    World.generate(seed=1).save(other)
    # Resuming a directory collected in another world.
    args = ["--good", "300", "--chunk-good", "100", "--seed", "4", "--world", str(other)]
    code = main(["collect", *args, "--out", str(unsupervised), "--resume", "--quiet"])
    assert code == 2
    err = capsys.readouterr().err
    assert "cannot resume" in err and "world_id" in err and "Traceback" not in err
    # An existing job without --resume.
    assert main(["collect", "--good", "10", "--out", str(unsupervised), "--quiet"]) == 2
    assert "--resume" in capsys.readouterr().err
    # A negative seed.
    assert main(["collect", "--good", "10", "--seed", "-1", "--out", str(tmp_path / "x")]) == 2
    assert "seed must be >= 0" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--good", "0"], "expected a number > 0"),
        (["--good", "-3"], "expected a number > 0"),
        (["--good", "10", "--mode", "greedy"], "invalid choice: 'greedy'"),
        (["--good", "10", "--backend", "spark"], "invalid choice: 'spark'"),
    ],
)
def test_bad_arguments_are_refused(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit) as exc:
        main(["collect", *argv, "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_ray_backend_without_ray_is_a_clear_error(tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    code = main(["collect", "--good", "10", "--backend", "ray", "--out", str(tmp_path / "r")])
    assert code == 2
    assert "pip install" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()  # nothing written, so a local run can follow


@pytest.mark.parametrize("kind", ["1x67", "2x67"])
def test_export_images_writes_twelve_folders_of_pngs(unsupervised, tmp_path, capsys, kind):
    out = tmp_path / "images"
    assert main(["export-images", str(unsupervised), "--image", kind, "--out", str(out)]) == 0
    report = json.loads(capsys.readouterr().out)
    folders = sorted(p.name for p in out.iterdir() if p.is_dir())
    assert folders == sorted(vocabulary.FOLDERS)
    assert report["images"] == 300 and report["augmented"] == 0
    pngs = sorted(out.glob("*/*.png"))
    assert len(pngs) == 300
    with Image.open(pngs[0]) as image:
        assert image.mode == "L" and image.size == (67, 1 if kind == "1x67" else 2)
    counts = {name: len(list((out / name).glob("*.png"))) for name in vocabulary.FOLDERS}
    assert counts == {name: report[name]["images"] for name in vocabulary.FOLDERS}


def test_export_images_matches_scan_to_image(unsupervised, tmp_path, capsys):
    from selfnav.data.images import scan_to_image

    out = tmp_path / "images"
    assert main(["export-images", str(unsupervised), "--out", str(out)]) == 0
    shard = records.list_shards(unsupervised)[0]
    table = records.read_shard(shard)
    keep = np.flatnonzero(table.column("label").to_numpy(zero_copy_only=False) == "good")
    row = table.take([int(keep[0])])
    folder = records.folder_names(row)[0]
    png = out / folder / f"{shard.stem}-{0:07d}.png"
    expected = scan_to_image(records.ranges_array(row)[0], row.column("bearing_deg")[0].as_py())
    np.testing.assert_array_equal(np.asarray(Image.open(png)), expected)


def test_export_images_fill_tops_folders_up_and_reports_it(unsupervised, tmp_path, capsys):
    out = tmp_path / "filled"
    assert main(["export-images", str(unsupervised), "--out", str(out), "--fill", "40"]) == 0
    report = json.loads(capsys.readouterr().out)
    for name in vocabulary.FOLDERS:
        have = len(list((out / name).glob("*.png")))
        assert have == max(40, report[name]["images"] - report[name]["augmented"]) or have == 0
        assert report[name]["augmented"] == len(list((out / name).glob("aug-*.png")))
    assert report["augmented"] > 0
    assert json.loads((out / "export.json").read_text())["folders"] == {
        k: report[k] for k in vocabulary.FOLDERS
    }


def test_export_images_refuses_a_non_empty_output(unsupervised, tmp_path, capsys):
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "file").write_text("x")
    code = main(["export-images", str(unsupervised), "--out", str(tmp_path / "busy")])
    assert code == 2 and "not an empty directory" in capsys.readouterr().err


def test_export_has_the_layout_imagefolder_reads(unsupervised, tmp_path, capsys):
    # torchvision's ImageFolder: one sub-directory per class (sorted names), each holding
    # at least one file with an image extension. (torchvision itself cannot be installed
    # beside this machine's torch build, so the rules are checked directly.)
    out = tmp_path / "tv"
    assert main(["export-images", str(unsupervised), "--out", str(out), "--fill", "5"]) == 0
    classes = sorted(d.name for d in out.iterdir() if d.is_dir())
    assert classes == sorted(vocabulary.FOLDERS)
    for name in classes:
        files = list((out / name).iterdir())
        assert len(files) >= 5 and all(f.suffix == ".png" for f in files)
        with Image.open(files[0]) as img:
            assert img.mode == "L" and img.size == (67, 2)  # 2x67 by default


def test_stats_reports_counts_rates_and_draws_coverage(unsupervised, tmp_path, capsys):
    png = tmp_path / "stats.png"
    assert main(["stats", str(unsupervised), "--png", str(png)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["good"] == 300 and report["bad"] == report["records"] - 300
    assert sum(report["folders"].values()) == 300
    assert report["decisions_per_good"] >= 1.0
    assert 0 <= report["dead_end_rate"] <= 1
    assert png.stat().st_size > 1000


def test_stats_names_a_damaged_shard(unsupervised, tmp_path, capsys):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(unsupervised, copy)
    shard = copy / "part-000001.parquet"
    shard.write_bytes(shard.read_bytes()[:-50])
    assert main(["stats", str(copy)]) == 2
    assert "part-000001.parquet" in capsys.readouterr().err
