"""Ground-motion records: PEER NGA ``.AT2`` files and plain two-column (time, acceleration) files,
scaled to a target peak ground acceleration and cut to a duration.

All accelerations returned are in m/s^2; times in s.
"""

from __future__ import annotations

import hashlib
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rlt_common.errors import ConfigError, GroundMotionError

#: Standard gravity (m/s^2), used to convert records given in g.
STANDARD_GRAVITY = 9.80665

_UNIT_FACTORS = {'g': STANDARD_GRAVITY, 'm/s2': 1.0, 'gal': 0.01}
_NPTS_DT = re.compile(r'NPTS\s*=\s*(\d+)\s*,\s*DT\s*=\s*(\S+?)(?:\s*SEC\b|\s|,|$)', re.IGNORECASE)
_NUMBER = re.compile(r'[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?')


@dataclass(frozen=True)
class GroundMotion:
    """A uniformly sampled ground-acceleration history.

    Attributes:
        acceleration: Shape ``(n,)``, m/s^2, sample k at time ``k * dt``.
        dt: Sample interval (s).
        source: File the record came from.
        sha256: Hex digest of that file, for provenance.
        scale: Factor applied to the file's values after unit conversion (1.0 if unscaled).
        description: Free text from the file header.
    """

    acceleration: np.ndarray
    dt: float
    source: str
    sha256: str
    scale: float = 1.0
    description: str = ''

    @property
    def duration(self) -> float:
        """Time of the last sample (s)."""
        return (len(self.acceleration) - 1) * self.dt

    @property
    def pga(self) -> float:
        """Peak absolute acceleration (m/s^2)."""
        return float(np.max(np.abs(self.acceleration))) if len(self.acceleration) else 0.0


def resolve_path(path: str, base_dir: Path | None = None) -> Path:
    """Resolve ``package://PKG/rel`` (via the ament index), absolute, or ``base_dir``-relative paths.

    Raises:
        GroundMotionError: If a ``package://`` package is not installed.
    """
    if path.startswith('package://'):
        pkg, _, rel = path[len('package://'):].partition('/')
        try:
            from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        except ImportError as exc:  # pragma: no cover - ament_index_python ships with the wheels
            raise GroundMotionError(path, f'cannot resolve package:// URI ({exc})') from exc
        try:
            return Path(get_package_share_directory(pkg)) / rel
        except (PackageNotFoundError, LookupError, ValueError) as exc:
            raise GroundMotionError(path, f"package '{pkg}' is not installed (is AMENT_PREFIX_PATH set?)") from exc
    p = Path(path).expanduser()
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    return p


def _read_text(path: Path) -> tuple[str, str]:
    try:
        data = path.read_bytes()
    except FileNotFoundError as exc:
        raise GroundMotionError(str(path), 'file not found') from exc
    except IsADirectoryError as exc:
        raise GroundMotionError(str(path), 'is a directory, not a ground-motion file') from exc
    except OSError as exc:
        raise GroundMotionError(str(path), f'cannot read ({exc.strerror})') from exc
    try:
        return data.decode('ascii', errors='strict'), hashlib.sha256(data).hexdigest()
    except UnicodeDecodeError as exc:
        raise GroundMotionError(str(path), f'not a text file (byte {exc.start} is not ASCII)') from exc


def read_at2(path: Path) -> GroundMotion:
    """Read a PEER NGA ``.AT2`` record.

    The format is four header lines (title, event, units such as ``ACCELERATION TIME SERIES IN UNITS OF G``,
    and ``NPTS=  n, DT=  dt SEC``) followed by ``n`` values, any number per line.

    Returns:
        The record in m/s^2, unscaled.

    Raises:
        GroundMotionError: On a missing file, an unreadable header, unknown units, a value that is not a
            number, or a value count different from NPTS (e.g. a truncated file).
    """
    text, digest = _read_text(path)
    lines = text.splitlines()
    if len(lines) < 4:
        raise GroundMotionError(str(path), f'AT2 header needs 4 lines, file has {len(lines)}')
    m = _NPTS_DT.search(lines[3])
    if m is None:
        raise GroundMotionError(str(path), f"line 4 should read 'NPTS= n, DT= dt SEC', got {lines[3].strip()!r}")
    npts, dt_text = int(m.group(1)), m.group(2)
    if not _NUMBER.fullmatch(dt_text):
        raise GroundMotionError(str(path), f'line 4: DT {dt_text!r} is not a number')
    dt = float(dt_text)
    if not (dt > 0 and math.isfinite(dt)):
        raise GroundMotionError(str(path), f'DT must be > 0, got {dt_text}')
    if npts < 2:
        raise GroundMotionError(str(path), f'NPTS must be at least 2, got {npts}')
    units_line = lines[2].upper()
    if 'UNITS OF G' in units_line or re.search(r'\bIN G\b', units_line):
        factor = STANDARD_GRAVITY
    elif 'CM/S' in units_line or 'GAL' in units_line:
        factor = 0.01
    elif 'M/S' in units_line:
        factor = 1.0
    else:
        raise GroundMotionError(str(path), f'line 3 names no known units (g, cm/s2, m/s2): {lines[2].strip()!r}')
    values: list[float] = []
    for lineno, line in enumerate(lines[4:], start=5):
        for token in line.split():
            if not _NUMBER.fullmatch(token):  # float() would also take 'nan', 'inf' and '1_000'
                raise GroundMotionError(str(path), f'line {lineno}: {token[:40]!r} is not a number')
            values.append(float(token))
    if len(values) != npts:
        what = 'truncated file' if len(values) < npts else 'extra values'
        raise GroundMotionError(str(path), f'{what}: header says NPTS={npts}, found {len(values)} values')
    acc = np.asarray(values, dtype=float) * factor
    if not np.all(np.isfinite(acc)):
        raise GroundMotionError(str(path), 'contains non-finite values')
    return GroundMotion(acc, dt, str(path), digest, 1.0, ' / '.join(s.strip() for s in lines[:2]))


def read_two_column(path: Path, units: str) -> GroundMotion:
    """Read a plain text file of ``time acceleration`` rows (whitespace or comma separated, ``#`` comments).

    Args:
        path: The file.
        units: ``g``, ``m/s2`` or ``gal`` (cm/s^2).

    Raises:
        GroundMotionError: On a malformed row, fewer than 2 rows, or non-uniform sampling.
    """
    if units not in _UNIT_FACTORS:
        raise GroundMotionError(str(path), f"two-column files need ground_motion_units g, m/s2 or gal, got {units!r}")
    text, digest = _read_text(path)
    t, a = [], []
    for lineno, line in enumerate(text.splitlines(), start=1):
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        parts = line.replace(',', ' ').split()
        if len(parts) != 2:
            raise GroundMotionError(str(path),
                                    f'line {lineno}: expected 2 columns (time, acceleration), got {len(parts)}')
        try:
            t.append(float(parts[0]))
            a.append(float(parts[1]))
        except ValueError as exc:
            raise GroundMotionError(str(path), f'line {lineno}: {line!r} is not two numbers') from exc
    if len(t) < 2:
        raise GroundMotionError(str(path), f'needs at least 2 rows, found {len(t)}')
    tt = np.asarray(t)
    steps = np.diff(tt)
    dt = float(steps[0])
    if not dt > 0 or np.max(np.abs(steps - dt)) > 1e-6 * dt:
        raise GroundMotionError(str(path), 'time column is not uniformly increasing')
    if abs(tt[0]) > 1e-9:
        raise GroundMotionError(str(path), f'time column must start at 0, starts at {tt[0]!r}')
    acc = np.asarray(a) * _UNIT_FACTORS[units]
    if not np.all(np.isfinite(acc)):
        raise GroundMotionError(str(path), 'contains non-finite values')
    return GroundMotion(acc, dt, str(path), digest)


def load_ground_motion(path: str, *, units: str = 'auto', dt: float, target_pga: float = 0.0,
                       duration: float = 0.0, base_dir: Path | None = None) -> GroundMotion:
    """Load a record, resample it to ``dt``, cut it to ``duration`` and scale it to ``target_pga``.

    Args:
        path: ``.AT2`` file, two-column file, or ``package://`` URI.
        units: ``auto`` (from the AT2 header; two-column files then need explicit units), ``g``, ``m/s2``,
            ``gal``.
        dt: Integration time step (s); the record is linearly interpolated if its own step differs.
        target_pga: Peak of the cut record after scaling (m/s^2); 0 keeps the record's amplitude.
        duration: Length to keep (s): samples at ``0, dt, ..., duration - dt``, i.e.
            ``round(duration / dt)`` samples (the paper's 37 s gives 3700); 0 keeps the whole record.
        base_dir: Directory that relative paths are relative to.

    Returns:
        The excitation, one sample per integration step.
    """
    p = resolve_path(path, base_dir)
    if p.suffix.upper() == '.AT2':
        gm = read_at2(p)
        if units not in ('auto', 'g', 'm/s2', 'gal'):
            raise ConfigError('parameter', 'ground_motion_units', f'unknown units {units!r}')
    else:
        if units == 'auto':
            raise GroundMotionError(str(p), 'not an .AT2 file: set ground_motion_units to g, m/s2 or gal')
        gm = read_two_column(p, units)
    acc = gm.acceleration
    if abs(gm.dt - dt) > 1e-9 * dt:
        t_src = np.arange(len(acc)) * gm.dt
        t_new = np.arange(int(math.floor(gm.duration / dt + 1e-9)) + 1) * dt
        acc = np.interp(t_new, t_src, acc)
    if duration > 0:
        n = int(round(duration / dt))
        if n < 1:
            raise GroundMotionError(str(p), f'duration {duration!r} s is less than one step (dt = {dt} s)')
        if n > len(acc):
            raise GroundMotionError(str(p), f'duration {duration} s is longer than the record ({len(acc) * dt:.2f} s)')
        acc = acc[:n]
    scale = 1.0
    if target_pga > 0:
        peak = float(np.max(np.abs(acc)))
        if peak == 0:
            raise GroundMotionError(str(p), 'record is all zeros; cannot scale to a target PGA')
        scale = target_pga / peak
        acc = acc * scale
    return GroundMotion(np.ascontiguousarray(acc, dtype=float), dt, str(p), gm.sha256, scale, gm.description)
