"""The MRCLAM format as the authors distribute it, and its variations, on synthetic logs.

The UTIAS distribution is ``MRCLAM1.zip`` … ``MRCLAM9.zip``, each holding one top
folder ``MRCLAM_DatasetN/`` (dataset 4: ``MRSLAM_Dataset4/``) with ``Barcodes.dat``,
``Landmark_Groundtruth.dat`` and ``Robot{i}_{Odometry,Measurement,Groundtruth}.dat``
(four ``#`` header lines, tab separated, CRLF).  How the nine differ (the
module docstring of :mod:`estimation.datasets.mrclam` cites where each is
documented) is pinned by the ``test_dataset_*`` tests below.
"""

import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from estimation.datasets import calibrate, mrclam, replay

from .conftest import synthetic_log
from .test_mrclam import _same

NOISE = replay.ReplayNoise(
    sigma_speed=0.05, sigma_turn_rate=0.1, sigma_range=0.03, sigma_bearing=0.03, dt=0.02
)


@pytest.fixture(scope="module")
def log():
    return synthetic_log(seconds=20.0)


def _authors_zip(folder, path, top):
    """``folder`` zipped as the authors do (one top folder), plus files a loader must ignore."""
    with zipfile.ZipFile(path, "w") as z:
        for p in sorted(folder.iterdir()):
            z.write(p, f"{top}/{p.name}")
        z.writestr(f"{top}/Robot1_Measurement_x.dat", "not the original data\n1 2\n")
        z.writestr(f"{top}/loadMRCLAMdataSet.m", "% a script\n")
        z.writestr(f"__MACOSX/{top}/._Barcodes.dat", b"\x00\x05\x16\x07")
    return path


def test_the_authors_zip_with_its_top_folder_and_extra_files(tmp_path, log):
    folder = mrclam.write(log, tmp_path / "src")
    out = mrclam.load(_authors_zip(folder, tmp_path / "MRCLAM3.zip", "MRCLAM_Dataset3"))
    _same(out, log)
    assert out.name == "MRCLAM3"


@pytest.mark.parametrize("end", ["\r\n", "\n", "\r"])
@pytest.mark.parametrize("sep", ["\t", " ", "  \t "])
def test_line_ends_separators_and_header_lines(tmp_path, log, end, sep):
    folder = mrclam.write(log, tmp_path / "src")
    for p in folder.iterdir():
        lines = p.read_bytes().decode().splitlines()
        data = [sep.join(line.split()) + " " for line in lines if not line.startswith("#")]
        # a BOM, '#' lines, a plain-text column header above the data, a blank line
        head = ["\ufeff# UTIAS Multi-Robot Cooperative Localization and Mapping Dataset", "#"]
        head += ["Time [s]    x [m]    y [m]", ""]
        p.write_bytes(end.join(head + data + [""]).encode())
    _same(mrclam.load(folder), log)


def _drop_robot(log, subject):
    """``log`` without robot ``subject`` (the last) and its barcode."""
    robots = tuple(r for r in log.robots if r.subject != subject)
    robots = tuple(
        mrclam.RobotLog(
            r.subject, r.odometry, r.measurements[r.measurements[:, 1] != subject], r.groundtruth
        )  # fmt: skip
        for r in robots
    )
    bars = {b: s for b, s in log.barcodes.items() if s != subject}
    return mrclam.MrclamLog(log.name, robots, log.landmarks, bars, 0)


def test_robots_and_landmarks_are_counted_from_the_tables(tmp_path, log):
    two = _drop_robot(log, 3)
    two = mrclam.MrclamLog(two.name, two.robots, {**two.landmarks, 9: (5.0, 5.0)},
                           {**two.barcodes, 19: 9}, 0)  # fmt: skip
    out = mrclam.load(mrclam.write(two, tmp_path / "two"))
    assert out.size == 2 and sorted(out.landmarks) == [4, 5, 9]
    suite, lookup = replay.suite_for(out, NOISE)
    # 2 robots: one pair (2 ranges, 2 bearings); 3 landmarks × 2 robots × (range, bearing)
    assert sum(c.rows for c in suite.components) == 4 + 3 * 2 * 2 and len(lookup) == 2 + 3 * 2
    m = replay.metrics(replay.replay(out, "both", noise=NOISE))
    assert len(m["robots"]) == 2 and m["measurements_used"] > 0


def test_barcodes_and_the_robot_files_must_agree(tmp_path, log):
    folder = mrclam.write(log, tmp_path / "src")
    for k in ("Odometry", "Measurement", "Groundtruth"):
        (folder / f"Robot3_{k}.dat").unlink()
    with pytest.raises(mrclam.FormatError, match=r"Robot3_Odometry.dat: missing file \(Barcodes"):
        mrclam.load(folder)
    folder = mrclam.write(log, tmp_path / "dup")
    p = folder / "Barcodes.dat"
    p.write_text(p.read_text() + "  6 \t  12 \n")
    with pytest.raises(mrclam.FormatError, match="barcode 12 names two subjects"):
        mrclam.load(folder)
    folder = mrclam.write(log, tmp_path / "clash")
    p = folder / "Landmark_Groundtruth.dat"
    p.write_text(p.read_text() + "  2 \t 1.0 \t 1.0 \t 0.0 \t 0.0\n")
    with pytest.raises(mrclam.FormatError, match="subject 2 is a robot"):
        mrclam.load(folder)


@pytest.mark.parametrize(
    ("name", "line", "match"),
    [
        ("Robot1_Measurement.dat", "1000000003.0 \t 12 \t 1.0", "expected 4 finite numbers"),
        ("Robot2_Odometry.dat", "1000000003.0 \t 0.1 \t nan", "expected 3 finite numbers"),
        ("Landmark_Groundtruth.dat", "  7 \t 1.0 \t 1.0", "expected 5 finite numbers"),
        (
            "Robot1_Measurement.dat",
            "1000000003.0 \t 12.5 \t 1.0 \t 0.1",
            "expected an integer in column 2",
        ),
    ],
)
def test_a_bad_data_line_is_one_clear_error(tmp_path, log, name, line, match):
    folder = mrclam.write(log, tmp_path / "bad")
    p = folder / name
    p.write_text(p.read_text() + line + "\n")
    with pytest.raises(mrclam.FormatError, match=f"{name}:\\d+: {match}|{name}: {match}"):
        mrclam.load(folder)


def test_measurements_outside_the_truth_odometry_gaps_and_an_empty_file(tmp_path, log):
    t0, t1 = log.span()
    r1 = log.robots[0]
    odo = r1.odometry[(r1.odometry[:, 0] < t0 + 5.0) | (r1.odometry[:, 0] > t0 + 6.0)]  # 1 s gap
    outside = np.array([[t0 - 30.0, 2.0, 1.0, 0.1], [t1 + 30.0, 4.0, 2.0, 0.2]])
    meas = np.vstack([outside[:1], r1.measurements, outside[1:]])
    robots = (mrclam.RobotLog(1, odo, meas, r1.groundtruth), log.robots[1],
              mrclam.RobotLog(3, log.robots[2].odometry, np.zeros((0, 4)),
                              log.robots[2].groundtruth))  # fmt: skip
    odd = mrclam.MrclamLog(log.name, robots, log.landmarks, log.barcodes, 0)
    out = mrclam.load(mrclam.write(odd, tmp_path / "odd"))
    assert out.robots[2].measurements.shape == (0, 4)
    # the gap: the command before it is held through it
    np.testing.assert_array_equal(out.robots[0].command_at([t0 + 5.5]), r1.command_at([t0 + 5.0]))
    m = replay.metrics(replay.replay(out, "both", noise=NOISE))
    inside = sum(
        int(((r.measurements[:, 0] > t0) & (r.measurements[:, 0] <= t1)).sum()) for r in out.robots
    )
    assert m["measurements_used"] + m["gated"] + m["gated_on_target"] == inside
    assert m["team_rmse"] < m["dead_reckoning_team_rmse"]
    noise, _ = calibrate.calibrate(out, search=False)  # residuals outside the truth ignored
    assert noise.sigma_range == pytest.approx(0.02, rel=0.3)


def _command():
    """``examples/real_data.py`` as a module (its ``main(argv)``)."""
    import importlib.util

    path = Path(__file__).parents[3] / "examples" / "real_data.py"
    spec = importlib.util.spec_from_file_location("real_data", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_an_excerpt_of_the_authors_zip_runs_through_the_command(tmp_path, log):
    real_data = _command()
    z = _authors_zip(mrclam.write(log, tmp_path / "src"), tmp_path / "MRCLAM_Dataset7.zip",
                     "MRCLAM_Dataset7")  # fmt: skip
    noise = tmp_path / "noise.toml"
    assert real_data.main(["calibrate", str(z), "--no-search", "--out", str(noise)]) == 0
    assert real_data.main([str(z), "--noise", str(noise), "--out", str(tmp_path / "o")]) == 0
    assert (tmp_path / "o" / "real_data.json").is_file()


def test_a_bad_zip_is_one_error_line_and_nothing_written(tmp_path, log, capsys):
    real_data = _command()
    folder = mrclam.write(log, tmp_path / "src")
    p = folder / "Robot2_Odometry.dat"
    p.write_text(p.read_text() + "1000000003.0 \t 0.1\n")
    z = _authors_zip(folder, tmp_path / "MRCLAM_Dataset4.zip", "MRCLAM_Dataset4")
    (tmp_path / "junk.zip").write_bytes(b"PK\x03\x04 not a zip")
    for args in ([str(z)], [str(tmp_path / "junk.zip")], ["calibrate", str(z)]):
        out = tmp_path / "out"
        capsys.readouterr()
        assert real_data.main([*args, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err
        assert not out.exists()
    assert "Robot2_Odometry.dat:" in err and "expected 3 finite numbers" in err


def test_dataset_4_unpacks_to_an_mrslam_folder(tmp_path, log):
    # MRCLAM4.zip holds MRSLAM_Dataset4/, not MRCLAM_Dataset4/
    folder = mrclam.write(log, tmp_path / "src")
    out = mrclam.load(_authors_zip(folder, tmp_path / "MRCLAM4.zip", "MRSLAM_Dataset4"))
    _same(out, log)
    assert out.name == "MRCLAM4"
    shutil.copytree(folder, tmp_path / "MRSLAM_Dataset4")
    assert mrclam.load(tmp_path / "MRSLAM_Dataset4").name == "MRSLAM_Dataset4"


def test_dataset_8_fewer_landmarks_and_a_barcode_in_no_table(tmp_path, log):
    # Dataset 8: Barcodes.dat lists subjects 1-19 (14 landmarks, none numbered 20), and
    # its robots detect barcode 61, which no table maps: read, and the detections dropped.
    landmark = max(log.landmarks)
    barcodes = {b: s for b, s in log.barcodes.items() if s != landmark}
    landmarks = {s: p for s, p in log.landmarks.items() if s != landmark}
    robots = tuple(
        mrclam.RobotLog(r.subject, r.odometry, r.measurements[r.measurements[:, 1] != landmark],
                        r.groundtruth)
        for r in log.robots
    )  # fmt: skip
    small = mrclam.MrclamLog(log.name, robots, landmarks, barcodes, 0)
    folder = mrclam.write(small, tmp_path / "ds8")
    p = folder / "Robot1_Measurement.dat"
    t = log.robots[0].measurements[3, 0]
    p.write_text(p.read_text() + f"{t:.3f} \t  61 \t  1.500 \t  0.100\n")
    out = mrclam.load(folder)
    _same(out, small)
    assert out.unknown_barcodes == 1 and len(out.landmarks) == len(log.landmarks) - 1


def test_a_robot_detecting_its_own_barcode_is_dropped(tmp_path, log):
    folder = mrclam.write(log, tmp_path / "self")
    own = {s: b for b, s in log.barcodes.items()}[2]
    p = folder / "Robot2_Measurement.dat"
    t = log.robots[1].measurements[0, 0]
    p.write_text(p.read_text() + f"{t:.3f} \t  {own} \t  0.100 \t  0.000\n")
    out = mrclam.load(folder)
    assert out.unknown_barcodes == 1
    _same(out, log)


def test_dataset_9_odometry_that_steps_back_and_repeats_a_stamp(tmp_path, log):
    # Dataset 9's odometry files start with a line stamped after the second line's
    # stamp, and stamps repeat in every dataset: the rows are sorted (stably) and a
    # repeated stamp holds the command logged last.
    r = log.robots[0]
    stamps = np.round(r.odometry[:, 0], 3)  # as written (ms)
    first = [stamps[1] + 0.05, 0.294, 0.0]  # later than the second line
    repeat = [stamps[10], 0.0, 0.0]  # logged after the row of the same stamp
    odo = np.vstack([first, r.odometry[1:11], repeat, r.odometry[11:]])
    odd = mrclam.MrclamLog(log.name, (mrclam.RobotLog(1, odo, r.measurements, r.groundtruth),
                                      *log.robots[1:]), log.landmarks, log.barcodes, 0)  # fmt: skip
    out = mrclam.load(mrclam.write(odd, tmp_path / "ds9")).robots[0]
    assert (np.diff(out.odometry[:, 0]) >= 0).all()
    np.testing.assert_allclose(out.command_at([first[0]]), [first[1:]], atol=6e-4)
    np.testing.assert_array_equal(out.command_at([repeat[0]]), [repeat[1:]])
    np.testing.assert_allclose(out.command_at([stamps[9]]), [r.odometry[9, 1:]], atol=6e-4)


def test_a_truth_gap_at_the_common_start_moves_the_start(tmp_path, log):
    # The UTIAS ground truths have gaps of minutes: where one covers the common
    # start (robot 1's first stamp, 1 s in; robot 2 is lost from 0.5 s to 5 s), the
    # replay starts at the first time every robot's truth is defined, not from a
    # pose interpolated across the gap.
    t0, _ = log.span()
    r1, r2 = log.robots[:2]
    gt1 = r1.groundtruth[r1.groundtruth[:, 0] >= t0 + 1.0]
    gt2 = r2.groundtruth[(r2.groundtruth[:, 0] <= t0 + 0.5) | (r2.groundtruth[:, 0] >= t0 + 5.0)]
    robots = (mrclam.RobotLog(1, r1.odometry, r1.measurements, gt1),
              mrclam.RobotLog(2, r2.odometry, r2.measurements, gt2), log.robots[2])  # fmt: skip
    odd = mrclam.MrclamLog(log.name, robots, log.landmarks, log.barcodes, 0)
    out = mrclam.load(mrclam.write(odd, tmp_path / "gap"))
    assert out.span()[0] == pytest.approx(gt1[0, 0], abs=1e-3)  # inside robot 2's gap
    start = out.span(0.5)[0]
    assert start == pytest.approx(gt2[gt2[:, 0] >= t0 + 5.0][0, 0], abs=1e-3)
    res = replay.replay(out, "both", noise=NOISE, seconds=5.0)
    assert res.t[0] == start
    truth = np.concatenate([q.pose_at(np.array([start]), 0.5)[0] for q in out.robots])
    assert np.isfinite(truth).all()
    np.testing.assert_array_equal(res.x0, truth)
