"""Linear multi-degree-of-freedom structures for the numerical substructure.

A :class:`LinearModel` holds the mass, damping and stiffness matrices (``scipy.sparse`` CSC, shape
``(n, n)``), the ground influence vector ``iota`` (the DOFs the ground acceleration drives, shape ``(n,)``)
and the damper's influence vector ``b`` (shape ``(n,)``): the damper's deformation is ``b . u`` and its
force R acts on the structure as ``-b R``. The equation of motion is::

    M a + C v + K u = -M iota ag - b R

Builders: :func:`shear_building` (N stories from story masses and stiffnesses), :func:`load_matrices`
(``.npz`` or Matrix Market files), both with Rayleigh damping when no damping matrix is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.io
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from rlt_common.errors import ConfigError, ModelError

#: Models up to this many DOFs are solved for eigenvalues with dense LAPACK; larger ones with ARPACK.
DENSE_EIGEN_LIMIT = 600


@dataclass
class LinearModel:
    """Linear structure ``M a + C v + K u = -M iota ag - b R``.

    Attributes:
        mass: M (kg or kg m^2 per DOF), sparse ``(n, n)``, symmetric positive definite.
        damping: C (N s/m), sparse ``(n, n)``, symmetric positive semi-definite.
        stiffness: K (N/m), sparse ``(n, n)``, symmetric positive semi-definite.
        iota: Ground influence vector, shape ``(n,)`` (1 on DOFs in the direction of shaking).
        b: Damper influence vector, shape ``(n,)``: damper deformation ``b . u`` (m).
        source: Where the model came from, for messages.
    """

    mass: sp.csc_matrix
    damping: sp.csc_matrix
    stiffness: sp.csc_matrix
    iota: np.ndarray
    b: np.ndarray
    source: str = 'model'

    def __post_init__(self) -> None:
        n = self.mass.shape[0]
        for name, mat in (('M', self.mass), ('C', self.damping), ('K', self.stiffness)):
            if mat.shape != (n, n):
                raise ConfigError(self.source, name, f'shape {mat.shape} does not match M {self.mass.shape}')
            if not np.all(np.isfinite(mat.data)):
                raise ConfigError(self.source, name, 'has non-finite entries')
            if abs(mat - mat.T).max() > 1e-9 * max(abs(mat).max(), 1e-300):
                raise ConfigError(self.source, name, 'is not symmetric')
        for name, vec in (('iota', self.iota), ('b', self.b)):
            if vec.shape != (n,):
                raise ConfigError(self.source, name, f'shape {vec.shape}, expected ({n},)')
        if not np.any(self.b):
            raise ConfigError(self.source, 'damper', 'the damper influence vector is zero')
        if np.any(self.mass.diagonal() <= 0):
            i = int(np.argmax(self.mass.diagonal() <= 0))
            raise ConfigError(self.source, 'M', f'DOF {i + 1} has no mass (M[{i + 1},{i + 1}] = '
                              f'{self.mass.diagonal()[i]!r}); condense massless DOFs out first')

    @property
    def n_dof(self) -> int:
        """Number of DOFs n."""
        return int(self.mass.shape[0])

    @property
    def lumped(self) -> bool:
        """True when M is diagonal (solves with it are element-wise divisions)."""
        return bool(self.mass.nnz == int(np.count_nonzero(self.mass.diagonal())))

    def eigen(self, which: str = 'highest', k: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Undamped modes of ``K phi = omega^2 M phi``.

        Args:
            which: ``highest`` or ``lowest``.
            k: Number of modes.

        Returns:
            ``(omega, phi)``: circular frequencies (rad/s), shape ``(k,)`` ascending, and mass-normalised
            mode shapes, shape ``(n, k)``.
        """
        n = self.n_dof
        k = min(k, n)
        if n <= DENSE_EIGEN_LIMIT:
            idx = [n - k, n - 1] if which == 'highest' else [0, k - 1]
            w2, phi = scipy.linalg.eigh(self.stiffness.toarray(), self.mass.toarray(), subset_by_index=idx)
        else:
            # A fixed start vector: ARPACK's default is random, so a solve that converges did so by chance
            # (seen here: the top mode of a 1000-story building failed one run in a few dozen).
            v0 = np.random.default_rng(20260924).standard_normal(n)
            try:
                if which == 'highest':
                    # The top of a large model's spectrum is clustered: a bounded budget, then give up.
                    w2, phi = spla.eigsh(self.stiffness, k=k, M=self.mass, which='LA', tol=1e-6,
                                         maxiter=max(300, 20 * k), v0=v0)
                else:  # shift-invert about 0 for the lowest modes
                    w2, phi = spla.eigsh(self.stiffness, k=k, M=self.mass, sigma=-1e-6 * _scale(self), which='LM',
                                         v0=v0)
            except (spla.ArpackNoConvergence, RuntimeError) as exc:
                raise ModelError(f'{self.source}: eigenvalue solution did not converge ({exc})') from exc
            order = np.argsort(w2)
            w2, phi = w2[order], phi[:, order]
        return np.sqrt(np.clip(w2, 0.0, None)), phi

    def modal_damping_ratio(self, omega: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """Damping ratio ``phi' C phi / (2 omega)`` of mass-normalised modes (-), shape ``(k,)``."""
        c = np.einsum('ik,ik->k', phi, self.damping @ phi)
        return np.asarray(c / (2.0 * np.maximum(omega, 1e-300)))


def _scale(model: LinearModel) -> float:
    return float(abs(model.stiffness).max() / max(abs(model.mass).max(), 1e-300))


def rayleigh(mass: sp.spmatrix, stiffness: sp.spmatrix, ratio: float, omega_i: float, omega_j: float
             ) -> tuple[sp.csc_matrix, float, float]:
    """Rayleigh damping ``C = a0 M + a1 K`` with damping ratio ``ratio`` at ``omega_i`` and ``omega_j``.

    With ``omega_i == omega_j`` the damping is mass-proportional (``a1 = 0``) with ``ratio`` at omega_i.

    Returns:
        ``(C, a0, a1)``; a0 in 1/s, a1 in s.
    """
    if omega_i == omega_j:
        a0, a1 = 2.0 * ratio * omega_i, 0.0
    else:
        a0 = 2.0 * ratio * omega_i * omega_j / (omega_i + omega_j)
        a1 = 2.0 * ratio / (omega_i + omega_j)
    return sp.csc_matrix(a0 * mass + a1 * stiffness), a0, a1


def damper_vector(n: int, dof: int, reference_dof: int, source: str) -> np.ndarray:
    """Influence vector of a damper between 1-based ``dof`` and ``reference_dof`` (0: the ground)."""
    if not 1 <= dof <= n:
        raise ConfigError(source, 'damper_dof', f'{dof} is not a DOF of this {n}-DOF model (1..{n})')
    if not 0 <= reference_dof <= n or reference_dof == dof:
        raise ConfigError(source, 'damper_reference_dof', f'{reference_dof} must be 0 (ground) or another DOF 1..{n}')
    b = np.zeros(n)
    b[dof - 1] = 1.0
    if reference_dof:
        b[reference_dof - 1] = -1.0
    return b


def _with_damping(mass: sp.csc_matrix, stiffness: sp.csc_matrix, damping: sp.csc_matrix | None, iota: np.ndarray,
                  b: np.ndarray, ratio: float, modes: tuple[int, int], source: str) -> LinearModel:
    if damping is None:
        undamped = LinearModel(mass, sp.csc_matrix(mass.shape), stiffness, iota, b, source)
        hi = max(modes)
        if hi > undamped.n_dof:
            raise ConfigError(source, 'rayleigh_modes', f'mode {hi} does not exist in a {undamped.n_dof}-DOF model')
        omega, _ = undamped.eigen('lowest', hi)
        damping, _, _ = rayleigh(mass, stiffness, ratio, omega[modes[0] - 1], omega[modes[1] - 1])
    return LinearModel(mass, sp.csc_matrix(damping), stiffness, iota, b, source)


def shear_building(story_mass: np.ndarray, story_stiffness: np.ndarray, *, damping_ratio: float = 0.05,
                   rayleigh_modes: tuple[int, int] = (1, 2), damper_dof: int = 1, damper_reference_dof: int = 0,
                   source: str = 'shear_building') -> LinearModel:
    """An N-story shear building: floor i (1 = lowest) has mass m_i, story i (below floor i) stiffness k_i.

    Args:
        story_mass: m_1 .. m_N (kg), shape ``(N,)``.
        story_stiffness: k_1 .. k_N (N/m), shape ``(N,)``.
        damping_ratio: Rayleigh damping ratio at ``rayleigh_modes`` (-).
        rayleigh_modes: The two modes (1-based) given ``damping_ratio``; equal numbers give mass-proportional
            damping.
        damper_dof: Floor the damper acts on (1-based); ``damper_reference_dof`` the other end (0: ground), so a
            damper in story i joins floors i and i - 1.

    Returns:
        The model; DOF i is the displacement of floor i relative to the ground.
    """
    m = np.asarray(story_mass, dtype=float)
    k = np.asarray(story_stiffness, dtype=float)
    if m.ndim != 1 or m.shape != k.shape or len(m) < 1:
        raise ConfigError(source, 'story_mass',
                          f'story masses {m.shape} and stiffnesses {k.shape} must be equal-length lists')
    if np.any(~np.isfinite(m)) or np.any(m <= 0):
        raise ConfigError(source, 'story_mass', f'must be > 0 kg, got {float(m[~(np.isfinite(m) & (m > 0))][0])!r}')
    if np.any(~np.isfinite(k)) or np.any(k <= 0):
        raise ConfigError(source, 'story_stiffness',
                          f'must be > 0 N/m, got {float(k[~(np.isfinite(k) & (k > 0))][0])!r}')
    n = len(m)
    k_up = np.append(k[1:], 0.0)  # stiffness of the story above each floor
    stiffness = sp.diags([k + k_up, -k[1:], -k[1:]], [0, 1, -1], shape=(n, n), format='csc')
    mass = sp.diags(m, 0, format='csc')
    b = damper_vector(n, damper_dof, damper_reference_dof, source)
    return _with_damping(mass, stiffness, None, np.ones(n), b, damping_ratio, rayleigh_modes, source)


def uniform_shear_building_for_mode(omega1: float, total_mass: float, stories: int) -> tuple[np.ndarray, np.ndarray]:
    """Story masses and stiffnesses of a uniform N-story shear building whose first mode has circular
    frequency ``omega1`` (rad/s) and whose floors together weigh ``total_mass`` (kg).

    Uses the closed form ``omega_1 = 2 sqrt(k/m) sin(pi / (2 (2N + 1)))`` of a uniform shear building.
    """
    m = total_mass / stories
    k = m * (omega1 / (2.0 * math.sin(math.pi / (2.0 * (2 * stories + 1))))) ** 2
    return np.full(stories, m), np.full(stories, k)


def _read_npz(path: Path, source: str) -> dict[str, np.ndarray | sp.spmatrix]:
    try:
        with np.load(path, allow_pickle=False) as z:
            data: dict[str, np.ndarray | sp.spmatrix] = {key: z[key] for key in z.files}
    except (OSError, ValueError) as exc:
        raise ConfigError(source, '', f'cannot read as .npz ({exc})') from exc
    # scipy.sparse.save_npz layout of single matrices is not accepted: it holds one matrix, not a model.
    if 'format' in data and 'indptr' in data:
        raise ConfigError(source, '', 'is a single scipy.sparse matrix; save a model with keys M, K (and C, iota)')
    for key in list(data):
        # Sparse matrices stored as KEY_data / KEY_indices / KEY_indptr / KEY_shape (CSC).
        if key.endswith('_indptr'):
            base = key[: -len('_indptr')]
            try:
                data[base] = sp.csc_matrix((data.pop(f'{base}_data'), data.pop(f'{base}_indices'),
                                            data.pop(key)), shape=tuple(data.pop(f'{base}_shape')))
            except KeyError as exc:
                raise ConfigError(source, base, f'sparse matrix lacks {exc}') from exc
    return data


def save_model_npz(path: Path, mass: sp.spmatrix, stiffness: sp.spmatrix, damping: sp.spmatrix | None = None,
                   iota: np.ndarray | None = None, b: np.ndarray | None = None) -> None:
    """Write matrices in the ``.npz`` layout :func:`load_matrices` reads (sparse CSC parts per matrix)."""
    out: dict[str, Any] = {}
    for key, mat in (('M', mass), ('K', stiffness), ('C', damping)):
        if mat is None:
            continue
        csc = sp.csc_matrix(mat)
        out.update({f'{key}_data': csc.data, f'{key}_indices': csc.indices, f'{key}_indptr': csc.indptr,
                    f'{key}_shape': np.array(csc.shape)})
    for key, vec in (('iota', iota), ('b', b)):
        if vec is not None:
            out[key] = np.asarray(vec, dtype=float)
    np.savez(path, **out)


def _read_mtx(path: Path, source: str, key: str) -> sp.csc_matrix | np.ndarray:
    try:
        mat = scipy.io.mmread(str(path))
    except (OSError, ValueError) as exc:
        raise ConfigError(source, key, f'cannot read Matrix Market file {path} ({exc})') from exc
    return sp.csc_matrix(mat) if sp.issparse(mat) else np.asarray(mat, dtype=float)


def load_matrices(path: Path, *, damping_ratio: float = 0.05, rayleigh_modes: tuple[int, int] = (1, 2),
                  damper_dof: int = 1, damper_reference_dof: int = 0) -> LinearModel:
    """Load a model from files.

    * ``NAME.npz`` with ``M`` and ``K`` (dense arrays, or sparse as ``M_data``/``M_indices``/``M_indptr``/
      ``M_shape``, see :func:`save_model_npz`), optional ``C``, ``iota`` and ``b`` (the damper's influence
      vector; without it the damper joins ``damper_dof`` and ``damper_reference_dof``); or with ``story_mass``
      and ``story_stiffness`` (a shear building).
    * ``NAME_K.mtx`` (Matrix Market) with ``NAME_M.mtx`` beside it, optional ``NAME_C.mtx`` and
      ``NAME_iota.mtx``.

    ``iota`` defaults to ones (every DOF a translation in the direction of shaking). Without ``C``, Rayleigh
    damping with ``damping_ratio`` at ``rayleigh_modes``.

    Raises:
        ConfigError: naming the file and key on anything missing or inconsistent.
    """
    source = str(path)
    if not path.is_file():
        raise ConfigError(source, '', 'model file not found')
    if path.suffix == '.npz':
        data = _read_npz(path, source)
        if 'story_mass' in data or 'story_stiffness' in data:
            if not ('story_mass' in data and 'story_stiffness' in data):
                raise ConfigError(source, 'story_stiffness' if 'story_mass' in data else 'story_mass', 'missing')
            return shear_building(np.asarray(data['story_mass']), np.asarray(data['story_stiffness']),
                                  damping_ratio=damping_ratio, rayleigh_modes=rayleigh_modes, damper_dof=damper_dof,
                                  damper_reference_dof=damper_reference_dof, source=source)
        for key in ('M', 'K'):
            if key not in data:
                raise ConfigError(source, key, f'missing (keys present: {", ".join(sorted(data)) or "none"})')
        mats: dict[str, Any] = {key: sp.csc_matrix(data[key]) if key in data else None for key in ('M', 'K', 'C')}
        iota = np.asarray(data['iota'], dtype=float).ravel() if 'iota' in data else None
        b_given = np.asarray(data['b'], dtype=float).ravel() if 'b' in data else None
    elif path.name.endswith('_K.mtx'):
        b_given = None
        prefix = path.name[: -len('_K.mtx')]
        mats = {}
        for key in ('M', 'K', 'C'):
            f = path.with_name(f'{prefix}_{key}.mtx')
            if not f.is_file():
                if key == 'C':
                    mats[key] = None
                    continue
                raise ConfigError(source, key, f'{f.name} not found beside it')
            mats[key] = sp.csc_matrix(_read_mtx(f, source, key))
        f = path.with_name(f'{prefix}_iota.mtx')
        iota = np.asarray(_read_mtx(f, source, 'iota'), dtype=float).ravel() if f.is_file() else None
    else:
        raise ConfigError(source, '', 'expected a .npz file or a NAME_K.mtx Matrix Market file')
    n = mats['K'].shape[0]
    iota = np.ones(n) if iota is None else iota
    b = damper_vector(n, damper_dof, damper_reference_dof, source) if b_given is None else b_given
    return _with_damping(mats['M'], mats['K'], mats['C'], iota, b, damping_ratio, rayleigh_modes, source)


def lattice_model(nx: int, ny: int, nz: int, *, node_mass: float, spring: float, damping_ratio: float = 0.02,
                  source: str = 'lattice') -> LinearModel:
    """A 3-D lattice of ``nx * ny * nz`` lumped masses joined by springs to their six neighbours (one DOF each,
    the shaking direction), the bottom layer also tied to the ground: a sparse model of any size with the
    bandwidth of a 3-D finite-element mesh, for benchmarks. The damper acts on the top layer as on a rigid
    slab: its deformation is the layer's mean displacement, its force shared equally by the layer's nodes
    (``b = 1 / (nx ny)`` on each), so that it loads the layer's mass, not one node's.

    Args:
        node_mass: Mass of each node (kg).
        spring: Stiffness of each spring (N/m).
    """
    n = nx * ny * nz
    idx = np.arange(n).reshape(nz, ny, nx)
    rows, cols = [], []
    for a, b_ in ((idx[:, :, :-1], idx[:, :, 1:]), (idx[:, :-1, :], idx[:, 1:, :]), (idx[:-1], idx[1:])):
        rows.append(a.ravel())
        cols.append(b_.ravel())
    i = np.concatenate(rows)
    j = np.concatenate(cols)
    off = sp.coo_matrix((np.full(len(i), -spring), (i, j)), shape=(n, n))
    off = off + off.T
    diag = -np.asarray(off.sum(axis=1)).ravel()
    diag[idx[0].ravel()] += spring  # ground springs of the bottom layer
    stiffness = sp.csc_matrix(off + sp.diags(diag))
    mass = sp.diags(np.full(n, node_mass), format='csc')
    b = np.zeros(n)
    b[idx[-1].ravel()] = 1.0 / (nx * ny)
    return _with_damping(mass, stiffness, None, np.ones(n), b, damping_ratio, (1, 1), source)
