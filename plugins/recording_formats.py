"""The built-in recording formats: npz, npy, csv, motive, testbench, c3d, c3d-markers, trc, rosbag.

Each is a :class:`kinid.RecordingFormat` subclass registered through the
``register_recording_formats`` hook, exactly as a third-party plugin would; the readers and
writers they wrap are the public functions of :mod:`kinid.recording.formats` (one module per
format, documented there). Blocking this plugin (``KINID_DISABLE_PLUGINS=
kinid_plugins.recording_formats``) leaves kinid without these formats.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import kinid
from kinid.recording.format import RecordingFormat

if TYPE_CHECKING:
    from kinid.recording.recording import Recording

# each reader and writer is imported by the method that uses it: loading the plugins imports no
# numpy (``kinid --help``, ``kinid plugins``) and reading one format none of the others' modules

__all__ = [
    "NpzFormat",
    "NpyFormat",
    "KinidCsvFormat",
    "MotiveFormat",
    "TestbenchFormat",
    "C3dFormat",
    "C3dMarkersFormat",
    "TrcFormat",
    "RosbagFormat",
]


class NpzFormat(RecordingFormat):
    """NumPy archive of pose arrays (:mod:`kinid.recording.formats.npz`)."""

    name = "npz"
    suffixes = (".npz",)
    description = "NumPy archive: one (frames, 4, 4) array per body, optional 'time' and 'units'"

    def read(self, path: Path, *, allow_pickle: bool, units: str | None) -> Recording:
        """Read with :func:`kinid.recording.formats.npz.read_npz` (never unpickles)."""
        from kinid.recording.formats.npz import read_npz

        return read_npz(path, units=units)

    def write(self, recording: Recording, path: Path) -> None:
        """Write with :func:`kinid.recording.formats.npz.write_npz`."""
        from kinid.recording.formats.npz import write_npz

        write_npz(recording, path)


class NpyFormat(RecordingFormat):
    """Pickled dict of pose arrays, read only with ``allow_pickle`` (:mod:`...formats.npy`)."""

    name = "npy"
    suffixes = (".npy",)
    description = "pickled dict of (frames, 4, 4) arrays (np.save); needs allow_pickle"

    def read(self, path: Path, *, allow_pickle: bool, units: str | None) -> Recording:
        """Read with :func:`kinid.recording.formats.npy.read_npy`."""
        from kinid.recording.formats.npy import read_npy

        return read_npy(path, allow_pickle=allow_pickle, units=units)


class KinidCsvFormat(RecordingFormat):
    """The kinid wide CSV (:mod:`kinid.recording.formats.kinid_csv`).

    It claims no file by content (``sniff`` cannot tell), so a ``.csv`` that Motive's or the
    testbench's sniff recognises goes to those, any other ``.csv`` here.
    """

    name = "csv"
    suffixes = (".csv",)
    description = "kinid wide CSV: time, then <body>.x,y,z,qw,qx,qy,qz per body"

    def read(self, path: Path, *, allow_pickle: bool, units: str | None) -> Recording:
        """Read with :func:`kinid.recording.formats.kinid_csv.read_kinid_csv`."""
        from kinid.recording.formats.kinid_csv import read_kinid_csv

        return read_kinid_csv(path, units=units)

    def write(self, recording: Recording, path: Path) -> None:
        """Write with :func:`kinid.recording.formats.kinid_csv.write_kinid_csv`."""
        from kinid.recording.formats.kinid_csv import write_kinid_csv

        write_kinid_csv(recording, path)


class MotiveFormat(RecordingFormat):
    """OptiTrack Motive CSV exports (:mod:`kinid.recording.formats.motive`)."""

    name = "motive"
    suffixes = (".csv",)
    description = (
        "OptiTrack Motive CSV export: rigid bodies, quaternion rotations (file starts "
        "'Format Version')"
    )

    def read(self, path: Path, *, allow_pickle: bool, units: str | None) -> Recording:
        """Read with :func:`kinid.recording.formats.motive.read_motive`."""
        from kinid.recording.formats.motive import read_motive

        return read_motive(path, units=units)

    def sniff(self, path: Path) -> bool:
        """Whether the file's first cell is ``Format Version``."""
        from kinid.recording.formats.motive import sniff_motive

        return sniff_motive(path)


class TestbenchFormat(RecordingFormat):
    """Knee-testbench tracking CSVs (:mod:`kinid.recording.formats.testbench_csv`)."""

    __test__ = False  # not a pytest test class, whatever its name says

    name = "testbench"
    suffixes = (".csv",)
    description = (
        'knee-testbench tracking CSV: "base",,,,,,,"tool",,,,,,,"time"; x, y, z, qw, qx, qy, '
        "qz per body, metres"
    )

    def read(self, path: Path, *, allow_pickle: bool, units: str | None) -> Recording:
        """Read with :func:`kinid.recording.formats.testbench_csv.read_testbench`."""
        from kinid.recording.formats.testbench_csv import read_testbench

        return read_testbench(path, units=units)

    def sniff(self, path: Path) -> bool:
        """Whether the file's first row has the testbench layout."""
        from kinid.recording.formats.testbench_csv import sniff_testbench

        return sniff_testbench(path)


class C3dFormat(RecordingFormat):
    """C3D marker files, clusters fitted as rigid bodies (:mod:`kinid.recording.formats.c3d`)."""

    name = "c3d"
    suffixes = (".c3d",)
    description = (
        "C3D marker file (needs ezc3d): segment poses fitted to marker clusters defined in a "
        "<stem>.clusters.json sidecar or by SEGMENT:MARKER labels"
    )

    def read(self, path: Path, *, allow_pickle: bool, units: str | None) -> Recording:
        """Read with :func:`kinid.recording.formats.c3d.read_c3d` (sidecar or label clusters)."""
        from kinid.recording.formats.c3d import read_c3d

        return read_c3d(path, units=units)


class C3dMarkersFormat(RecordingFormat):
    """C3D markers as point measurements, no rigid fit (:func:`...formats.c3d.read_c3d_markers`).

    It shares ``.c3d`` with ``c3d`` (registered first, so the default); ``--format c3d-markers``
    selects it.
    """

    name = "c3d-markers"
    suffixes = (".c3d",)
    description = (
        "C3D marker file (needs ezc3d), every marker a point on its segment: SEGMENT:MARKER "
        "labels, a <stem>.clusters.json sidecar or --map MARKER=SEGMENT"
    )

    def read(self, path: Path, *, allow_pickle: bool, units: str | None) -> Recording:
        """Read with :func:`kinid.recording.formats.c3d.read_c3d_markers`."""
        from kinid.recording.formats.c3d import read_c3d_markers

        return read_c3d_markers(path, units=units)


class TrcFormat(RecordingFormat):
    """OpenSim marker files (:mod:`kinid.recording.formats.trc`)."""

    name = "trc"
    suffixes = (".trc",)
    description = (
        "OpenSim .trc marker file, every marker a point on its segment (SEGMENT:MARKER names, "
        "a <stem>.clusters.json sidecar or --map MARKER=SEGMENT); written in mm"
    )

    def read(self, path: Path, *, allow_pickle: bool, units: str | None) -> Recording:
        """Read with :func:`kinid.recording.formats.trc.read_trc`."""
        from kinid.recording.formats.trc import read_trc

        return read_trc(path, units=units)

    def write(self, recording: Recording, path: Path) -> None:
        """Write with :func:`kinid.recording.formats.trc.write_trc`."""
        from kinid.recording.formats.trc import write_trc

        write_trc(recording, path)

    def sniff(self, path: Path) -> bool:
        """Whether the file starts with ``PathFileType``."""
        from kinid.recording.formats.trc import sniff_trc

        return sniff_trc(path)


class RosbagFormat(RecordingFormat):
    """ROS 1 ``.bag`` and ROS 2 bags (sqlite3, MCAP) via rosbags (:mod:`...formats.rosbag`)."""

    name = "rosbag"
    suffixes = (".bag", ".db3", ".mcap")
    description = (
        "ROS bag (ROS 1 .bag, ROS 2 directory / .db3 / .mcap): pose topics and tf frames, "
        "aligned on one stream's stamps; needs rosbags (kinid[ros])"
    )
    size_limited = False  # read message by message: only the pose topics are kept

    def read(self, path: Path, *, allow_pickle: bool, units: str | None) -> Recording:
        """Read with :func:`kinid.recording.formats.rosbag.read_rosbag`."""
        from kinid.recording.formats.rosbag import read_rosbag

        return read_rosbag(path, units=units)


@kinid.hookimpl
def register_recording_formats(register):
    """Register the built-in formats (suffix ties go to the first: c3d before c3d-markers)."""
    formats = (NpzFormat, NpyFormat, KinidCsvFormat, MotiveFormat, TestbenchFormat, C3dFormat)
    for fmt in (*formats, C3dMarkersFormat, TrcFormat, RosbagFormat):
        register(fmt)
