import shutil
import tarfile
import zipfile

import numpy as np
import pytest

from estimation.datasets import mrclam

from .conftest import synthetic_log


def _same(a, b):
    assert a.size == b.size and a.landmarks == b.landmarks and a.barcodes == b.barcodes
    for r, s in zip(a.robots, b.robots, strict=True):
        for f in ("odometry", "measurements", "groundtruth"):
            np.testing.assert_allclose(getattr(r, f), getattr(s, f), atol=6e-4)


def test_a_written_log_reads_back_from_a_folder_a_zip_and_a_tar_xz(tmp_path, synthetic_dir):
    log = synthetic_log()
    _same(mrclam.load(synthetic_dir), log)
    z = tmp_path / "MRCLAM_Dataset9.zip"
    with zipfile.ZipFile(z, "w") as f:
        for p in synthetic_dir.iterdir():
            f.write(p, f"MRCLAM_Dataset9/{p.name}")
    _same(mrclam.load(z), log)
    t = tmp_path / "syn.tar.xz"
    with tarfile.open(t, "w:xz") as f:
        f.add(synthetic_dir, "syn")
    _same(mrclam.load(t), log)
    assert mrclam.load(t).name == "syn"


def test_lf_line_ends_and_unknown_barcodes(tmp_path):
    log = synthetic_log(seconds=10.0)
    folder = mrclam.write(log, tmp_path / "lf", crlf=False)
    assert b"\r\n" not in (folder / "Robot1_Odometry.dat").read_bytes()
    p = folder / "Robot2_Measurement.dat"
    p.write_text(p.read_text() + "1000000009.5 \t 77 \t 1.0 \t 0.1\n")  # barcode 77: in no table
    out = mrclam.load(folder)
    assert out.unknown_barcodes == 1
    assert len(out.robots[1].measurements) == len(log.robots[1].measurements)


def test_a_malformed_line_names_the_file_and_the_line(tmp_path, synthetic_dir):
    folder = tmp_path / "bad"
    shutil.copytree(synthetic_dir, folder)
    p = folder / "Robot3_Groundtruth.dat"
    lines = p.read_text().splitlines()
    lines[6] = "1000000000.1 \t 0.5 \t oops \t 0.0"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(mrclam.FormatError, match=r"Robot3_Groundtruth.dat:7: expected 4 finite"):
        mrclam.load(folder)
    (folder / "Barcodes.dat").unlink()
    with pytest.raises(mrclam.FormatError, match="missing file Barcodes.dat"):
        mrclam.load(folder)
    with pytest.raises(mrclam.FormatError, match="no such file"):
        mrclam.load(tmp_path / "nothing")


def test_a_robot_that_saw_nothing_is_read(tmp_path, synthetic_dir):
    folder = tmp_path / "blind"
    shutil.copytree(synthetic_dir, folder)
    (folder / "Robot3_Measurement.dat").write_text("# header only\r\n")
    assert mrclam.load(folder).robots[2].measurements.shape == (0, 4)
    (folder / "Robot3_Odometry.dat").write_text("# header only\r\n")
    with pytest.raises(mrclam.FormatError, match="Robot3_Odometry.dat: no data lines"):
        mrclam.load(folder)


def test_a_missing_robot_file_is_named(tmp_path, synthetic_dir):
    folder = tmp_path / "miss"
    shutil.copytree(synthetic_dir, folder)
    (folder / "Robot2_Measurement.dat").unlink()
    with pytest.raises(mrclam.FormatError, match="Robot2_Measurement.dat: missing file"):
        mrclam.load(folder)


def test_commands_are_held_and_truth_is_nan_in_gaps():
    odo = np.array([[10.0, 0.1, 0.2], [11.0, 0.3, -0.1]])
    gt = np.array([[9.0, 0.0, 0.0, 3.1], [10.0, 1.0, 0.0, -3.1], [13.0, 2.0, 0.0, -3.1]])
    r = mrclam.RobotLog(1, odo, np.zeros((0, 4)), gt)
    np.testing.assert_array_equal(
        r.command_at([9.5, 10.0, 10.99, 11.0, 50.0]),
        [[0, 0], [0.1, 0.2], [0.1, 0.2], [0.3, -0.1], [0.3, -0.1]],
    )
    p = r.pose_at(np.array([9.5, 11.0, 20.0]), max_gap=2.0)
    np.testing.assert_allclose(p[0], [0.5, 0.0, -np.pi], atol=1e-9)  # heading across ±π, wrapped
    assert np.isnan(p[1:]).all()


def test_the_mrclam6_excerpt_reads_by_format(mrclam6_excerpt):
    log = mrclam.load(mrclam6_excerpt)
    assert log.size == 5 and len(log.landmarks) == 15
    t0, t1 = log.span()
    assert 0 < t1 - t0 <= 60.0
