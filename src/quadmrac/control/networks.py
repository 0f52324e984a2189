"""Small neural networks: a one-hidden-layer feed-forward net, its kernels, online backprop, files.

The paper (section III-B-2, III-D, III-E) uses MATLAB's default fitting network: one hidden
layer of ``tansig`` (= tanh) neurons, a linear output layer, ``mapminmax`` normalisation of the
inputs and targets to [-1, 1], trained by ``trainlm`` with a random 70/15/15 division and early
stopping; then, in flight, an online back-propagation step (eq. 54-55) whenever the error
exceeds 0.0005. This module holds the net on plain NumPy arrays, compiled (Numba) single-sample
kernels for use inside a compiled flight loop, the online update and the file format; the LM
training is :mod:`quadmrac.learning.lm`, the NARX helpers :mod:`quadmrac.learning.narx`.

Network
-------
:class:`FFNN` holds eight float64 arrays::

    x_min, x_max   (n_in,)          input range (mapminmax settings)
    y_min, y_max   (n_out,)         target range
    W1 (H, n_in), b1 (H,)           hidden layer, tanh
    W2 (n_out, H), b2 (n_out,)      output layer, linear

and computes, for one input ``x`` (original units)::

    xn = 2 (x - x_min) / (x_max - x_min) - 1                 (mapminmax, to [-1, 1])
    h  = tanh(W1 xn + b1)
    yn = W2 h + b2                                           (normalised output)
    y  = (yn + 1) (y_max - y_min) / 2 + y_min                (mapminmax reverse)

Flat parameter vector (:mod:`quadmrac.learning.ffnn_params`: ``pack_params``, ``unpack_params``,
``jacobian``, with ``init_ffnn``: what training needs, not flight)::

    theta = [W1.ravel() (row-major, index j*n_in + i), b1, W2.ravel() (row-major), b2]

Units of the online update (:func:`online_update`, :func:`ffnn_online_update_one`)
---------------------------------------------------------------------------------
``e`` is the output error *target - output* in ORIGINAL target units (the same units as ``y``),
so a positive ``lr`` moves the output toward the target. The threshold test
``max|e| > threshold`` is made on that original-unit error. Before back-propagation ``e`` is
converted to normalised units through the mapminmax gain, ``e_n = 2 e / (y_max - y_min)``;
``lr`` acts in normalised units: the step is exactly ``theta += lr * grad_theta(-1/2 |e_n|^2)``,
i.e. gradient descent on half the squared normalised error, with ``delta_out = e_n`` (linear
output; the paper's ``y(1 - y) e`` is for logistic outputs) and
``delta_h = (1 - h^2) * (W2^T delta_out)`` computed with the weights *before* the step (eq. 55's
double sum is ordinary back-propagation). Inputs are normalised with the stored x range.

All arrays of a net are updated in place by the online update: the dataclass is frozen (its
fields cannot be rebound), not its arrays. Use :meth:`FFNN.copy` to keep the offline weights.
"""

from __future__ import annotations

import json
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..numba_cache import njit
from ..io import atomic_write

ARRAY_NAMES = ("x_min", "x_max", "y_min", "y_max", "W1", "b1", "W2", "b2")
FILE_FORMAT = "quadmrac.ffnn"
FILE_VERSION = 1


class WeightsError(ValueError):
    """A network file is missing, unreadable or inconsistent; the message names the file."""


# --------------------------------------------------------------------------------------------
# The network
# --------------------------------------------------------------------------------------------


def _as_array(a, name: str, ndim: int) -> np.ndarray:
    arr = np.ascontiguousarray(np.asarray(a, dtype=np.float64))
    if arr.ndim != ndim:
        raise ValueError(f"FFNN.{name} must have {ndim} dimension(s), got shape {arr.shape}")
    if not arr.flags.writeable:
        arr = arr.copy()
    return arr


@dataclass(frozen=True, eq=False)
class FFNN:
    """One hidden tanh layer, linear output, mapminmax normalisation (see the module doc)."""

    x_min: np.ndarray
    x_max: np.ndarray
    y_min: np.ndarray
    y_max: np.ndarray
    W1: np.ndarray
    b1: np.ndarray
    W2: np.ndarray
    b2: np.ndarray

    def __post_init__(self) -> None:
        for name in ARRAY_NAMES:
            ndim = 2 if name in ("W1", "W2") else 1
            object.__setattr__(self, name, _as_array(getattr(self, name), name, ndim))
        problem = _shape_problem({n: getattr(self, n).shape for n in ARRAY_NAMES})
        if problem:
            raise ValueError(f"FFNN: {problem}")

    @property
    def n_in(self) -> int:
        return self.W1.shape[1]

    @property
    def n_hidden(self) -> int:
        return self.W1.shape[0]

    @property
    def n_out(self) -> int:
        return self.W2.shape[0]

    @property
    def n_params(self) -> int:
        return n_params(self.n_in, self.n_hidden, self.n_out)

    def arrays(self) -> tuple[np.ndarray, ...]:
        """``(W1, b1, W2, b2, x_min, x_max, y_min, y_max)``: the argument order of the kernels."""
        return (self.W1, self.b1, self.W2, self.b2, self.x_min, self.x_max, self.y_min, self.y_max)

    def copy(self) -> "FFNN":
        return FFNN(**{n: getattr(self, n).copy() for n in ARRAY_NAMES})


def _shape_problem(shapes: dict) -> str | None:
    """None if the eight shapes are consistent with each other, else what is wrong."""
    for name in ARRAY_NAMES:
        want = 2 if name in ("W1", "W2") else 1
        if len(shapes[name]) != want:
            return f"array '{name}' must be {want}-D, got shape {tuple(shapes[name])}"
    H, n_in = shapes["W1"]
    n_out = shapes["W2"][0]
    expected = {
        "x_min": (n_in,), "x_max": (n_in,), "y_min": (n_out,), "y_max": (n_out,),
        "W1": (H, n_in), "b1": (H,), "W2": (n_out, H), "b2": (n_out,),
    }
    if H < 1 or n_in < 1 or n_out < 1:
        return f"empty network: W1 has shape {tuple(shapes['W1'])}, W2 {tuple(shapes['W2'])}"
    for name in ARRAY_NAMES:
        if tuple(shapes[name]) != expected[name]:
            return (f"array '{name}' has shape {tuple(shapes[name])}, inconsistent with "
                    f"W1 {tuple(shapes['W1'])} and W2 {tuple(shapes['W2'])} "
                    f"(expected {expected[name]})")
    return None


def n_params(n_in: int, n_hidden: int, n_out: int) -> int:
    """Length of the flat parameter vector."""
    return n_hidden * n_in + n_hidden + n_out * n_hidden + n_out


def mapminmax_apply(x, x_min, x_max) -> np.ndarray:
    """MATLAB ``mapminmax('apply')`` to [-1, 1]: ``2 (x - x_min) / (x_max - x_min) - 1``."""
    return 2.0 * (np.asarray(x, dtype=np.float64) - x_min) / (x_max - x_min) - 1.0


def mapminmax_reverse(yn, y_min, y_max) -> np.ndarray:
    """MATLAB ``mapminmax('reverse')`` from [-1, 1]: ``(yn + 1) (y_max - y_min) / 2 + y_min``."""
    return (np.asarray(yn, dtype=np.float64) + 1.0) * (y_max - y_min) / 2.0 + y_min


def _forward_norm(W1, b1, W2, b2, Xn):
    h = np.tanh(Xn @ W1.T + b1)
    return h @ W2.T + b2, h


def forward(net: FFNN, X) -> np.ndarray:
    """Outputs in original units: X (N, n_in) -> Y (N, n_out); a vector (n_in,) -> (n_out,)."""
    X = np.asarray(X, dtype=np.float64)
    single = X.ndim == 1
    X2 = X[None, :] if single else X
    if X2.ndim != 2 or X2.shape[1] != net.n_in:
        raise ValueError(f"forward: X must have shape (N, {net.n_in}), got {X.shape}")
    yn, _ = _forward_norm(net.W1, net.b1, net.W2, net.b2, mapminmax_apply(X2, net.x_min, net.x_max))
    Y = mapminmax_reverse(yn, net.y_min, net.y_max)
    return Y[0] if single else Y


@njit(cache=True, inline="always")
def flat_weights(a, s, n_in, n_h, n_out):
    """(W1, b1, W2, b2) as views of a flat array from offset s (the laws' layout:
    W1 row-major, b1, W2 row-major, b2). Inlined, so the views cost no reference counting."""
    W1 = a[s:s + n_h * n_in].reshape((n_h, n_in))
    b1 = a[s + n_h * n_in:s + n_h * n_in + n_h]
    s2 = s + n_h * n_in + n_h
    W2 = a[s2:s2 + n_out * n_h].reshape((n_out, n_h))
    b2 = a[s2 + n_out * n_h:s2 + n_out * n_h + n_out]
    return W1, b1, W2, b2


@njit(cache=True, inline="always")
def flat_ranges(a, o, n_in, n_out):
    """(x_min, x_max, y_min, y_max) as views of a flat array from offset o."""
    return (a[o:o + n_in], a[o + n_in:o + 2 * n_in], a[o + 2 * n_in:o + 2 * n_in + n_out],
            a[o + 2 * n_in + n_out:o + 2 * n_in + 2 * n_out])


@njit(cache=True, inline="always")  # views made by the laws' ticks cost no refcount
def ffnn_forward_one(W1, b1, W2, b2, x_min, x_max, y_min, y_max, x, out):
    """Forward pass of one sample, original units in and out; writes ``out`` (n_out,).

    No allocation: the hidden activations are used as they are computed.
    """
    H, n_in = W1.shape
    n_out = W2.shape[0]
    for o in range(n_out):
        out[o] = b2[o]
    for j in range(H):
        a = b1[j]
        for i in range(n_in):
            a += W1[j, i] * (2.0 * (x[i] - x_min[i]) / (x_max[i] - x_min[i]) - 1.0)
        hj = math.tanh(a)
        for o in range(n_out):
            out[o] += W2[o, j] * hj
    for o in range(n_out):
        out[o] = (out[o] + 1.0) * (y_max[o] - y_min[o]) / 2.0 + y_min[o]


@njit(cache=True, inline="always")  # views made by the laws' ticks cost no refcount
def ffnn_online_update_one(W1, b1, W2, b2, x_min, x_max, y_min, y_max, x, e, lr, threshold):
    """One online back-propagation step (eq. 54-55, corrected) in place; True if it updated.

    ``e`` (n_out,) = target - output at ``x``, in original target units; nothing changes
    unless ``max|e| > threshold``. ``lr`` acts in normalised units (see the module doc).
    No allocation.
    """
    H, n_in = W1.shape
    n_out = W2.shape[0]
    emax = 0.0
    for o in range(n_out):
        ae = abs(e[o])
        if not ae <= emax:  # also catches NaN, which then fails the threshold test below
            emax = ae
    if not emax > threshold:
        return False
    for j in range(H):
        a = b1[j]
        for i in range(n_in):
            a += W1[j, i] * (2.0 * (x[i] - x_min[i]) / (x_max[i] - x_min[i]) - 1.0)
        hj = math.tanh(a)
        back = 0.0
        for o in range(n_out):
            d_o = 2.0 * e[o] / (y_max[o] - y_min[o])
            back += W2[o, j] * d_o
            W2[o, j] += lr * d_o * hj
        d_h = (1.0 - hj * hj) * back
        for i in range(n_in):
            W1[j, i] += lr * d_h * (2.0 * (x[i] - x_min[i]) / (x_max[i] - x_min[i]) - 1.0)
        b1[j] += lr * d_h
    for o in range(n_out):
        b2[o] += lr * (2.0 * e[o] / (y_max[o] - y_min[o]))
    return True


def online_update(net: FFNN, x, e, lr: float, threshold: float = 0.0005) -> bool:
    """NumPy online back-propagation step on ``net`` in place; True if it updated.

    Same rule and units as :func:`ffnn_online_update_one`: ``e`` = target - output at ``x``
    in original target units (a scalar is allowed for one output), update only if
    ``max|e| > threshold``; ``e_n = 2 e / (y_max - y_min)``, ``delta_out = e_n``,
    ``delta_h = (1 - h^2) (W2^T delta_out)`` with the pre-step W2, then
    ``W2 += lr delta_out h^T, b2 += lr delta_out, W1 += lr delta_h xn^T, b1 += lr delta_h``.
    """
    x = np.asarray(x, dtype=np.float64).reshape(net.n_in)
    e = np.asarray(e, dtype=np.float64).reshape(net.n_out)
    if not np.max(np.abs(e)) > threshold:
        return False
    xn = 2.0 * (x - net.x_min) / (net.x_max - net.x_min) - 1.0
    h = np.tanh(net.W1 @ xn + net.b1)
    d_out = 2.0 * e / (net.y_max - net.y_min)
    d_h = (1.0 - h * h) * (net.W2.T @ d_out)
    W1, b1, W2, b2 = net.W1, net.b1, net.W2, net.b2  # in place (the dataclass is frozen)
    W2 += lr * np.outer(d_out, h)
    b2 += lr * d_out
    W1 += lr * np.outer(d_h, xn)
    b1 += lr * d_h
    return True


# --------------------------------------------------------------------------------------------
# Files: <path>.npz (arrays only) + <path>.json (metadata and shapes), written atomically
# --------------------------------------------------------------------------------------------


def _base(path) -> Path:
    p = Path(path)
    if p.suffix in (".npz", ".json"):
        p = p.with_suffix("")
    return p


def save_ffnn(path_without_ext, net: FFNN, metadata: dict | None = None) -> tuple[Path, Path]:
    """Write ``<path>.npz`` (the eight arrays, ``np.savez``) and ``<path>.json``, atomically.

    The JSON holds ``{"format", "version", "arrays": {name: shape}, "metadata": metadata}``;
    ``metadata`` must be JSON-serialisable (strict JSON: no NaN). A trailing ``.npz``/``.json``
    on the path is dropped. Returns the two paths.
    """
    base = _base(path_without_ext)
    npz, js = base.with_name(base.name + ".npz"), base.with_name(base.name + ".json")
    doc = {"format": FILE_FORMAT, "version": FILE_VERSION,
           "arrays": {n: list(getattr(net, n).shape) for n in ARRAY_NAMES},
           "metadata": {} if metadata is None else metadata}
    try:
        text = json.dumps(doc, indent=2, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"save_ffnn: metadata is not JSON-serialisable: {exc}") from None
    arrays = {n: getattr(net, n) for n in ARRAY_NAMES}
    atomic_write(npz, lambda f: np.savez(f, **arrays))
    atomic_write(js, lambda f: f.write((text + "\n").encode("utf-8")))
    return npz, js


def _one_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


def load_ffnn(path_without_ext, expected_shapes=None) -> tuple[FFNN, dict]:
    """Read a net written by :func:`save_ffnn`; return ``(net, metadata)``.

    Never unpickles. Checks: both files exist and parse, the eight arrays and no others, each
    floating-point, shapes consistent with each other and with the JSON, finite values,
    x_max > x_min and y_max > y_min. ``expected_shapes`` may be ``(n_in, n_hidden, n_out)``
    or a dict ``{array name: shape}``. Any problem raises :class:`WeightsError` with one line
    naming the file and what is wrong.
    """
    base = _base(path_without_ext)
    npz, js = base.with_name(base.name + ".npz"), base.with_name(base.name + ".json")

    def fail(file, msg):
        raise WeightsError(f"{file}: {msg}")

    if not npz.is_file():
        fail(npz, "file not found")
    if not js.is_file():
        fail(js, "file not found (the metadata file must sit next to the .npz)")
    if not zipfile.is_zipfile(npz):
        fail(npz, "not a valid .npz archive (not a zip file)")
    arrays = {}
    try:
        with np.load(npz, allow_pickle=False) as data:
            names = set(data.files)
            for name in ARRAY_NAMES:
                if name not in names:
                    fail(npz, f"missing array '{name}' (has: {', '.join(sorted(names)) or 'none'})")
            extra = sorted(names - set(ARRAY_NAMES))
            if extra:
                fail(npz, f"unexpected array(s) {', '.join(repr(n) for n in extra)}")
            for name in ARRAY_NAMES:
                try:
                    arrays[name] = data[name]
                except WeightsError:
                    raise
                except Exception as exc:  # corrupt member, CRC error, object array, ...
                    fail(npz, f"cannot read array '{name}' ({_one_line(exc)})")
    except WeightsError:
        raise
    except Exception as exc:  # not a zip, truncated archive, ...
        fail(npz, f"not a valid .npz archive ({_one_line(exc)})")

    for name, a in arrays.items():
        if not np.issubdtype(a.dtype, np.floating):
            fail(npz, f"array '{name}' has dtype {a.dtype}, expected floating point")
    problem = _shape_problem({n: a.shape for n, a in arrays.items()})
    if problem:
        fail(npz, problem)
    for name in ARRAY_NAMES:
        if not np.all(np.isfinite(arrays[name])):
            fail(npz, f"array '{name}' contains non-finite values (NaN or inf)")
    for lo, hi in (("x_min", "x_max"), ("y_min", "y_max")):
        bad = np.flatnonzero(~(arrays[hi] > arrays[lo]))
        if bad.size:
            fail(npz, f"{hi} <= {lo} at index {int(bad[0])} "
                      f"({float(arrays[hi][bad[0]])!r} <= {float(arrays[lo][bad[0]])!r})")

    if expected_shapes is not None:
        if isinstance(expected_shapes, dict):
            want = {k: tuple(v) for k, v in expected_shapes.items()}
        else:
            n_in, H, n_out = (int(v) for v in expected_shapes)
            want = {"W1": (H, n_in), "W2": (n_out, H)}
        for name, shape in want.items():
            if name not in arrays:
                raise ValueError(f"expected_shapes names unknown array {name!r}")
            if arrays[name].shape != shape:
                fail(npz, f"array '{name}' has shape {arrays[name].shape}, expected {shape}")

    try:
        doc = json.loads(js.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        fail(js, f"invalid JSON ({_one_line(exc)})")
    if not isinstance(doc, dict) or doc.get("format") != FILE_FORMAT:
        fail(js, f"not a {FILE_FORMAT} metadata file (missing or wrong 'format')")
    if doc.get("version") != FILE_VERSION:
        fail(js, f"unsupported version {doc.get('version')!r} (expected {FILE_VERSION})")
    shapes = doc.get("arrays")
    if not isinstance(shapes, dict):
        fail(js, "missing 'arrays' (the array shapes)")
    for name in ARRAY_NAMES:
        rec = shapes.get(name)
        if not isinstance(rec, list) or tuple(rec) != arrays[name].shape:
            fail(js, f"shape of '{name}' recorded as {rec!r} but the .npz holds "
                     f"{list(arrays[name].shape)}")
    metadata = doc.get("metadata", {})
    if not isinstance(metadata, dict):
        fail(js, "'metadata' must be a JSON object")
    return FFNN(**{n: arrays[n].astype(np.float64) for n in ARRAY_NAMES}), metadata
