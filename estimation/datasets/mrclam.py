"""The UTIAS Multi-Robot Cooperative Localization and Mapping (MRCLAM) dataset format.

K. Y. K. Leung, Y. Halpern, T. D. Barfoot, H. H. T. Liu, "The UTIAS multi-robot
cooperative localization and mapping dataset", International Journal of Robotics
Research 30(8), 2011.  A dataset is one folder of tab- or space-separated text
files (``#`` header lines, CRLF, LF or CR line ends, times in Unix seconds; the
authors' files have four ``#`` lines, tabs and CRLF):

=============================  ====================================================
``Robot{i}_Odometry.dat``      t [s], commanded forward speed [m/s], turn rate [rad/s]
``Robot{i}_Measurement.dat``   t [s], barcode, range [m], bearing [rad] (robot frame, CCW)
``Robot{i}_Groundtruth.dat``   t [s], x [m], y [m], heading [rad]
``Landmark_Groundtruth.dat``   subject, x [m], y [m], σx [m], σy [m]
``Barcodes.dat``               subject, barcode
=============================  ====================================================

Nothing about one dataset is assumed: the robots are the ``Robot{i}_*`` file
sets present (``i`` = their subject numbers, consecutive from 1), and every
subject of ``Barcodes.dat`` that is not a landmark must be one of them; the
barcodes come from ``Barcodes.dat``, the landmarks from
``Landmark_Groundtruth.dat``.  A measurement whose barcode is in no table, or
names a subject that is neither a robot present nor a landmark (or the observer
itself), is dropped and counted (:attr:`MrclamLog.unknown_barcodes`).  Other
files (``Robot*_Measurement_x.dat``, a third party's preprocessing; scripts;
a zip's ``__MACOSX/``) are ignored.  :func:`load` reads a folder, a ``.zip`` as
the authors distribute it (``MRCLAM1.zip`` … ``MRCLAM9.zip``, each holding one
folder: ``MRCLAM_DatasetN/``, for dataset 4 ``MRSLAM_Dataset4/``) or a
``.tar.xz`` / ``.tar.gz`` / ``.tar``.

How the nine datasets differ, each read without a setting: ``Barcodes.dat``
maps other barcodes to the subjects in each; dataset 8 has 14 landmarks
(subjects 6–19) and its robots detect barcode 61, which no table maps (dropped
and counted); dataset 9's landmarks stand elsewhere (barriers were placed for
occlusions); its odometry files begin with a line stamped after the next one,
and stamps repeat in every dataset (rows sorted stably; a repeated stamp holds
the command logged last); ground-truth tracks have gaps of minutes
(:meth:`MrclamLog.span` starts where every robot's is defined).

The odometry is the *commanded* speed and turn rate, held until the next stamp
(zero-order hold, :meth:`RobotLog.command_at`); before the first stamp the robot
is commanded to stand still.
"""

from __future__ import annotations

import io
import re
import tarfile
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: Files every dataset has besides the per-robot ones.
COMMON_FILES = ("Barcodes.dat", "Landmark_Groundtruth.dat")
#: The per-robot files: name pattern and column count.
ROBOT_FILES = {"Odometry": 3, "Measurement": 4, "Groundtruth": 4}
_ROBOT_RE = re.compile(r"^Robot(\d+)_Odometry\.dat$")


class FormatError(ValueError):
    """A dataset file is missing or a line is malformed (the message names file and line)."""


@dataclass(frozen=True)
class RobotLog:
    """One robot's three logs, each sorted by time (stable).

    Attributes
    ----------
    subject : int
        The robot's subject number (1-based, as in ``Barcodes.dat``).
    odometry : ndarray, shape (K, 3)
        ``t [s], v [m/s], ω [rad/s]`` commanded, held until the next row.
    measurements : ndarray, shape (M, 4)
        ``t [s], subject, range [m], bearing [rad]``: the barcode already mapped to
        the subject it names (robots and landmarks only).
    groundtruth : ndarray, shape (G, 4)
        ``t [s], x [m], y [m], θ [rad]``.
    """

    subject: int
    odometry: np.ndarray
    measurements: np.ndarray
    groundtruth: np.ndarray

    def command_at(self, t: np.ndarray) -> np.ndarray:
        """Commanded ``(v, ω)`` in force at times ``t`` (zero-order hold), shape (..., 2).

        The row with the latest stamp ``≤ t``; zero before the first stamp.
        """
        t = np.asarray(t, dtype=float)
        i = np.searchsorted(self.odometry[:, 0], t, side="right") - 1
        out = self.odometry[np.clip(i, 0, None), 1:].copy()
        out[i < 0] = 0.0
        return out

    def pose_at(self, t: np.ndarray, max_gap: float = np.inf) -> np.ndarray:
        """Ground-truth pose at ``t`` by linear interpolation (heading unwrapped), (..., 3).

        NaN outside the ground truth's span and inside a gap between samples
        longer than ``max_gap`` [s].
        """
        t = np.asarray(t, dtype=float)
        g = self.groundtruth
        th = np.unwrap(g[:, 3])
        out = np.stack([np.interp(t, g[:, 0], c) for c in (g[:, 1], g[:, 2], th)], axis=-1)
        i = np.searchsorted(g[:, 0], t, side="right")
        outside = (i == 0) | ((i == len(g)) & (t > g[-1, 0]))
        gap = np.diff(g[:, 0], prepend=-np.inf, append=np.inf)[i] > max_gap
        out[outside | (gap & ~np.isin(t, g[:, 0]))] = np.nan
        out[..., 2] = (out[..., 2] + np.pi) % (2 * np.pi) - np.pi
        return out


@dataclass(frozen=True)
class MrclamLog:
    """A whole dataset.

    Attributes
    ----------
    name : str
        The folder's name.
    robots : tuple of RobotLog
        In subject order, subjects 1..N.
    landmarks : dict of int to (float, float)
        Landmark subject → known position [m].
    barcodes : dict of int to int
        Barcode → subject.
    unknown_barcodes : int
        Measurements dropped: barcode in no table, or a subject neither robot nor landmark.
    """

    name: str
    robots: tuple[RobotLog, ...]
    landmarks: dict[int, tuple[float, float]]
    barcodes: dict[int, int]
    unknown_barcodes: int

    @property
    def size(self) -> int:
        """Number of robots N."""
        return len(self.robots)

    def span(self, max_gap: float = np.inf) -> tuple[float, float]:
        """``(t0, t1)`` [s]: where every robot has ground truth.

        ``t0`` is the first and ``t1`` the last time at which every robot's
        ground truth is defined, neither outside its samples nor inside a gap
        between them longer than ``max_gap`` [s] (:meth:`RobotLog.pose_at`): a
        Vicon track lost at the common start (the UTIAS logs have gaps of
        minutes) does not give an interpolated start.  Before its first odometry
        stamp a robot is commanded to stand still.
        """
        t0 = max(r.groundtruth[0, 0] for r in self.robots)
        t1 = min(r.groundtruth[-1, 0] for r in self.robots)
        if t1 > t0 and np.isfinite(max_gap):
            # Where every robot is defined is a union of intervals, each opening and
            # closing at some robot's stamp: the first and last such stamp bound it.
            stamps = np.unique(np.concatenate([r.groundtruth[:, 0] for r in self.robots]))
            stamps = stamps[(stamps >= t0) & (stamps <= t1)]
            ok = np.ones(len(stamps), dtype=bool)
            for r in self.robots:
                ok &= np.isfinite(r.pose_at(stamps, max_gap)[:, 0])
            t0, t1 = (stamps[ok][0], stamps[ok][-1]) if ok.any() else (t1, t0)
        if not t1 > t0:
            raise FormatError(f"{self.name}: the robots' ground truths do not overlap in time")
        return float(t0), float(t1)


# --------------------------------------------------------------------------- reading
def read_table(
    path: Path,
    columns: int,
    sort: bool = False,
    allow_empty: bool = False,
    integers: tuple[int, ...] = (),
) -> np.ndarray:
    """A numeric table: ``columns`` numbers per line, tab or space separated.

    Skipped: ``#`` lines, blank lines, and header lines above the first data
    line (text that does not start with a number, e.g. ``Time [s]  x [m]``).  LF,
    CRLF or CR line ends; a UTF-8 byte-order mark is ignored.  ``sort``: rows
    sorted by the first column (time), stably.  ``integers``: the (0-based)
    columns that must hold whole numbers (subjects, barcodes).

    Raises
    ------
    FormatError
        The file is missing, or a data line does not hold ``columns`` finite
        numbers, or not a whole number where ``integers`` says (the message names
        the file and the line number).
    """
    if not path.is_file():
        raise FormatError(f"{path}: missing file")
    text = path.read_bytes().decode("utf-8-sig", errors="replace")
    rows: list[list[float]] = []
    for number, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.split()
        try:
            values = [float(p) for p in parts]
        except ValueError:
            values = []
        if not rows and not values and not _number(parts[0]):
            continue  # a header line above the data
        if len(values) != columns or not all(np.isfinite(values)):
            raise FormatError(f"{path}:{number}: expected {columns} finite numbers, got {s[:80]!r}")
        for c in integers:
            if values[c] != round(values[c]):
                raise FormatError(
                    f"{path}:{number}: expected an integer in column {c + 1}, got {parts[c]!r}"
                )
        rows.append(values)
    if not rows:
        if allow_empty:  # a robot that saw nothing
            return np.zeros((0, columns))
        raise FormatError(f"{path}: no data lines")
    out = np.array(rows, dtype=float)
    return out[np.argsort(out[:, 0], kind="stable")] if sort else out


def _number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _dataset_folder(root: Path) -> Path:
    """The folder holding ``Barcodes.dat``: ``root`` or the one folder below it that does."""
    if (root / "Barcodes.dat").is_file():
        return root
    found = sorted(p.parent for p in root.rglob("Barcodes.dat"))
    if len(found) == 1:
        return found[0]
    if not found:
        raise FormatError(f"{root}: missing file Barcodes.dat (not an MRCLAM dataset)")
    raise FormatError(f"{root}: several datasets inside ({', '.join(map(str, found))})")


def load(path: str | Path) -> MrclamLog:
    """Read an MRCLAM dataset from a folder, a ``.zip`` or a ``.tar(.xz|.gz|.bz2)``.

    Raises
    ------
    FormatError
        Missing path or file, an unreadable archive, a malformed line, no robot,
        or robots not numbered 1..N.
    """
    path = Path(path)
    if not path.exists():
        raise FormatError(f"{path}: no such file or directory")
    if path.is_dir():
        return _load_folder(_dataset_folder(path))
    with tempfile.TemporaryDirectory(prefix="mrclam-") as tmp:
        try:
            if zipfile.is_zipfile(path):
                with zipfile.ZipFile(path) as z:
                    z.extractall(tmp)
            elif tarfile.is_tarfile(path):
                with tarfile.open(path) as t:
                    t.extractall(tmp, filter="data")
            else:
                raise FormatError(f"{path}: not a folder, a .zip or a .tar archive")
        except (zipfile.BadZipFile, tarfile.TarError, OSError, EOFError) as e:
            raise FormatError(f"{path}: unreadable archive ({e})") from e
        return _load_folder(_dataset_folder(Path(tmp)), name=path.name.split(".")[0])


def _load_folder(folder: Path, name: str | None = None) -> MrclamLog:
    subjects = sorted(int(m.group(1)) for p in folder.iterdir() if (m := _ROBOT_RE.match(p.name)))
    bar_path = folder / "Barcodes.dat"
    bars = read_table(bar_path, 2, integers=(0, 1))
    barcodes = {int(b): int(s) for s, b in bars}
    if len(barcodes) < len(bars):
        codes, counts = np.unique(bars[:, 1], return_counts=True)
        raise FormatError(f"{bar_path}: barcode {int(codes[counts > 1][0])} names two subjects")
    lm_path = folder / "Landmark_Groundtruth.dat"
    lms = read_table(lm_path, 5, integers=(0,))
    landmarks = {int(r[0]): (float(r[1]), float(r[2])) for r in lms}
    if len(landmarks) < len(lms):
        raise FormatError(f"{lm_path}: a landmark subject is listed twice")
    # The robots: subjects of Barcodes.dat that are not landmarks, and the Robot{i} file sets.
    listed = sorted(set(barcodes.values()) - set(landmarks))
    for s in listed:
        if s not in subjects:
            raise FormatError(
                f"{folder / f'Robot{s}_Odometry.dat'}: missing file (Barcodes.dat lists subject "
                f"{s}, which is not a landmark)"
            )
    if not subjects:
        raise FormatError(f"{folder}: missing file Robot1_Odometry.dat (no robot logs)")
    if subjects != list(range(1, len(subjects) + 1)):
        raise FormatError(f"{folder}: expected robots numbered 1..N, got {subjects}")
    both = sorted(set(subjects) & set(landmarks))
    if both:
        raise FormatError(f"{lm_path}: subject {both[0]} is a robot (Robot{both[0]}_*.dat)")
    known = set(subjects) | set(landmarks)
    robots, unknown = [], 0
    for s in subjects:
        tables = {
            k: read_table(
                folder / f"Robot{s}_{k}.dat",
                c,
                sort=True,
                allow_empty=k == "Measurement",
                integers=(1,) if k == "Measurement" else (),
            )
            for k, c in ROBOT_FILES.items()
        }
        meas = tables["Measurement"]
        subject = np.array([barcodes.get(int(b), -1) for b in meas[:, 1]], dtype=float)
        keep = np.isin(subject, list(known)) & (subject != s)
        unknown += int((~keep).sum())
        meas = np.column_stack([meas[keep, 0], subject[keep], meas[keep, 2:]])
        gt = tables["Groundtruth"]
        gt = gt[np.unique(gt[:, 0], return_index=True)[1]]  # one pose per stamp (the first)
        robots.append(RobotLog(s, tables["Odometry"], meas, gt))
    return MrclamLog(name or folder.name, tuple(robots), landmarks, barcodes, unknown)


# --------------------------------------------------------------------------- writing
def write(log: MrclamLog, folder: str | Path, crlf: bool = True) -> Path:
    """Write ``log`` in the MRCLAM format (four ``#`` header lines per file) into ``folder``.

    Used by the tests to cut excerpts and to write synthetic logs; the
    measurements are written with their subjects' barcodes.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    end = "\r\n" if crlf else "\n"
    head = (
        "# UTIAS Multi-Robot Cooperative Localization and Mapping Dataset{0}"
        "# written by coopnav{0}# {1}{0}# columns{0}"
    )
    code = {s: b for b, s in log.barcodes.items()}

    def put(name: str, rows: np.ndarray, fmt: str) -> None:
        buf = io.StringIO()
        buf.write(head.format(end, name))
        for r in rows:
            buf.write(fmt.format(*r) + end)
        (folder / name).write_bytes(buf.getvalue().encode())

    put("Barcodes.dat", sorted((s, b) for b, s in log.barcodes.items()), "{0:3d} \t {1:3d}")
    put(
        "Landmark_Groundtruth.dat",
        [(s, x, y, 0.0, 0.0) for s, (x, y) in sorted(log.landmarks.items())],
        "{0:3d} \t {1:.8f} \t {2:.8f} \t {3:.8f} \t {4:.8f}",
    )
    for r in log.robots:
        put(f"Robot{r.subject}_Odometry.dat", r.odometry, "{0:.3f} \t {1:.3f} \t {2:.3f}")
        put(
            f"Robot{r.subject}_Groundtruth.dat",
            r.groundtruth,
            "{0:.3f} \t {1:.8f} \t {2:.8f} \t {3:.8f}",
        )
        m = [(t, code[int(s)], rg, b) for t, s, rg, b in r.measurements]
        put(f"Robot{r.subject}_Measurement.dat", m, "{0:.3f} \t {1:d} \t {2:.3f} \t {3:.3f}")
    return folder


def excerpt(log: MrclamLog, seconds: float) -> MrclamLog:
    """The first ``seconds`` of every robot's logs from the common start (for tests)."""
    t0, _ = log.span()
    t1 = t0 + seconds

    def cut(a: np.ndarray) -> np.ndarray:
        return a[a[:, 0] <= t1]

    robots = tuple(
        RobotLog(r.subject, cut(r.odometry), cut(r.measurements), cut(r.groundtruth))
        for r in log.robots
    )
    return MrclamLog(log.name, robots, log.landmarks, log.barcodes, 0)
