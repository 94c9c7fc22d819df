"""The filters' C backend: ``AngularStateEKF(..., backend="c")`` and ``PoseEKF(..., backend="c")``.

The first use builds runtime/c and generated/c (with the small binding shim below) into
one shared library in the user's cache folder (``$ANGLESTATE_CACHE_DIR``, else
``$XDG_CACHE_HOME/anglestate``, else ``~/.cache/anglestate``, in ``c/``), named by a hash of
the sources, the compiler (its path and ``--version``) and the flags; later processes load
it. A library is trusted only when the SHA-256 of its bytes matches the manifest written
beside it and it reports the key it was built for; anything else is rebuilt. Both files
are written to a temporary name in the same folder and renamed into place, so a
concurrent process sees a whole library or none.

The filters validate every argument with the Python filter's own checks (the same
messages), hand the step to C through ctypes, and, when the C refuses a step, rerun it on a
Python filter set to the C filter's state to raise exactly the exception the Python
backend raises (docs/c-backend.md).
"""

import ctypes
import hashlib
import json
import os
import shlex
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from .filters import (
    BEARING_MODE,
    DEFAULT_CIRCLE_MARGIN,
    POSE_MODE,
    AngularStateEKF,
    PoseEKF,
    SingularGeometryError,
    _covariance,
)
from .mount import ZERO_MOUNT
from .triangulation import DEFAULT_EPSILON
from .validation import positive_scalar

FORMAT = 1
ENVIRONMENT_VARIABLE = "ANGLESTATE_CACHE_DIR"
FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-ffp-contract=off")
MAX_LANDMARKS = 32  # ANGLESTATE_MAX_LANDMARKS of the build (the headers' default)

PACKAGE = Path(__file__).resolve().parent.parent  # the anglestate package (the repository in development)
RUNTIME_C = Path(__file__).resolve().parent / "c"
GENERATED_C = PACKAGE / "generated" / "c"

OK, ERR_NONFINITE, ERR_SINGULAR, ERR_ARGUMENT, ERR_INDEX, ERR_COVARIANCE, ERR_INDEFINITE = range(7)
STATUS_NAMES = {
    ERR_NONFINITE: "ANGLESTATE_ERR_NONFINITE",
    ERR_SINGULAR: "ANGLESTATE_ERR_SINGULAR",
    ERR_ARGUMENT: "ANGLESTATE_ERR_ARGUMENT",
    ERR_INDEX: "ANGLESTATE_ERR_INDEX",
    ERR_COVARIANCE: "ANGLESTATE_ERR_COVARIANCE",
    ERR_INDEFINITE: "indefinite covariance",
}

# The binding shim, compiled into the library with the sources. It includes the angular
# filter's translation unit to reach its static helpers, and adds, before the filter's own
# predict and update, what the Python filter does and the C does not: the _still_psd test
# of each intermediate covariance at the point Python tests it (status 6, nothing
# changed), and the NIS of the update path taken (the C does not keep it).
SHIM = r"""
#include "anglestate_angular_ekf.c"

#define CPY_INDEFINITE 6

const char *anglestate_cpy_key(void) { return CPY_KEY; }

/* Python's _still_psd (the same operations). */
static int cpy_still_psd(const anglestate_real m[9])
{
    const anglestate_real tol = ANGLESTATE_R(1e-9);
    anglestate_real scale = ANGLESTATE_R(0.0), a00, a01, a02, a11, a12, a22, d0, d1, l10, l20, l21;
    int i;
    for (i = 0; i < 9; ++i) {
        scale = anglestate_fmax(scale, anglestate_fabs(m[i]));
    }
    if (scale == ANGLESTATE_R(0.0)) {
        return 1;
    }
    a00 = m[0] / scale; a01 = m[1] / scale; a02 = m[2] / scale;
    a11 = m[4] / scale; a12 = m[5] / scale; a22 = m[8] / scale;
    d0 = a00 + tol;
    if (!(d0 > ANGLESTATE_R(0.0))) {
        return 0;
    }
    l10 = a01 / d0;
    l20 = a02 / d0;
    d1 = a11 + tol - l10 * a01;
    if (!(d1 > ANGLESTATE_R(0.0))) {
        return 0;
    }
    l21 = (a12 - l20 * a01) / d1;
    return a22 + tol - l20 * a02 - l21 * l21 * d1 > ANGLESTATE_R(0.0);
}

/* _commit_pose's test: H C H^T of the best basis. 0: indefinite. */
static int cpy_commit_pose_ok(const anglestate_angular_ekf *ekf, const anglestate_real pose[3],
                              const anglestate_real c[9])
{
    ekf_basis basis;
    anglestate_real bearings[3], transformed[9];
    int best[3];
    if (!ekf_all_finite(pose, 3) || !ekf_all_finite(c, 9)) {
        return 1; /* the filter refuses it itself */
    }
    ekf_best_basis(ekf->landmarks, ekf->count, pose, c, best);
    ekf_make_basis(ekf->landmarks, best, ekf->epsilon, &basis);
    if (ekf_bearings_of(pose, c, &basis, bearings, transformed) != 0) {
        return 1;
    }
    return cpy_still_psd(transformed);
}

int anglestate_cpy_angular_predict(anglestate_angular_ekf *ekf, const anglestate_real delta[3],
                                   const anglestate_real delta_covariance[9])
{
    anglestate_real sigma[9], moved[3], moved_sigma[9], bearings[3], f[9], g[9], covariance[9];
    anglestate_real reliability[1], next[3], next_covariance[9];
    const anglestate_real *d = delta, *s = sigma;
    ekf_triangulation t;
    int status = ekf_check_covariance(delta_covariance, sigma);
    if (status != ANGLESTATE_OK || !ekf_all_finite(delta, 3)) {
        return anglestate_angular_ekf_predict(ekf, delta, delta_covariance);
    }
    if (ekf->mounted) {
        anglestate_real a[9];
        anglestate_sensor_displacement_kernel(delta, ekf->mount, moved, a);
        ekf_sandwich(a, sigma, moved_sigma, 3, 3);
        d = moved;
        s = moved_sigma;
    }
    if (ekf->mode == ANGLESTATE_EKF_BEARING_MODE) {
        int ok;
        anglestate_angular_state_predict_kernel(ekf->bearings, ekf->basis_landmarks, d, bearings, f, g, reliability);
        ok = !ekf_singular(reliability[0], ekf->singular_threshold) && ekf_all_finite(f, 9)
             && ekf_all_finite(bearings, 3) && ekf_all_finite(g, 9);
        if (ok) {
            ekf_sandwich(f, ekf->covariance, covariance, 3, 3);
            ekf_add_sandwich(g, s, covariance, 3, 3);
            ok = ekf_all_finite(covariance, 9);
        }
        if (ok) {
            if (!cpy_still_psd(covariance)) {
                return CPY_INDEFINITE;
            }
            if (ekf_angular_ok(ekf, bearings, covariance, &t)) {
                return anglestate_angular_ekf_predict(ekf, delta, delta_covariance);
            }
        }
    }
    anglestate_pose_compose_kernel(ekf->sensor_pose, d, next, f, g);
    ekf_sandwich(f, ekf->sensor_covariance, next_covariance, 3, 3);
    ekf_add_sandwich(g, s, next_covariance, 3, 3);
    if (ekf_all_finite(next, 3) && ekf_all_finite(next_covariance, 9)
        && (!cpy_still_psd(next_covariance) || !cpy_commit_pose_ok(ekf, next, next_covariance))) {
        return CPY_INDEFINITE;
    }
    return anglestate_angular_ekf_predict(ekf, delta, delta_covariance);
}

/* y^2 / S of a bearing update from `pose` (covariance p, H = h_row or h_row J). */
static anglestate_real cpy_nis(const anglestate_angular_ekf *ekf, const anglestate_real pose[3],
                               const anglestate_real *jacobian, const anglestate_real p[9], int landmark,
                               anglestate_real bearing, anglestate_real noise)
{
    anglestate_real predicted[1], h_row[3], h[3], ph[3], innovation, variance;
    int c, r;
    anglestate_bearing_to_landmark_kernel(pose, &ekf->landmarks[2 * landmark], predicted, h_row);
    for (c = 0; c < 3; ++c) {
        h[c] = jacobian == 0 ? h_row[c]
                             : h_row[0] * jacobian[c] + h_row[1] * jacobian[3 + c] + h_row[2] * jacobian[6 + c];
    }
    innovation = anglestate_wrap_angle(bearing - predicted[0]);
    for (r = 0; r < 3; ++r) {
        ph[r] = p[3 * r] * h[0] + p[3 * r + 1] * h[1] + p[3 * r + 2] * h[2];
    }
    variance = h[0] * ph[0] + h[1] * ph[1] + h[2] * ph[2] + noise;
    return innovation * innovation / variance;
}

/* The update with this detection's variance `noise` (Python checked the arguments); *nis
 * the NIS of the path taken when the status is OK. */
int anglestate_cpy_angular_update(anglestate_angular_ekf *ekf, int landmark, anglestate_real bearing,
                                  anglestate_real noise, int *accepted, anglestate_real *nis)
{
    anglestate_real bearings[3], covariance[9], next[3], next_covariance[9];
    ekf_triangulation t;
    int status, gated_out, k;
    *accepted = 0;
    status = ekf_check_update(ekf, landmark, bearing);
    if (status != ANGLESTATE_OK) {
        return status;
    }
    if (ekf->mode == ANGLESTATE_EKF_BEARING_MODE) {
        for (k = 0; k < 3 && ekf->basis[k] != landmark; ++k) {
        }
        if (k < 3) {
            const anglestate_real innovation = anglestate_wrap_angle(bearing - ekf->bearings[k]);
            status = ekf_basis_update(ekf, k, bearing, noise, bearings, covariance, &gated_out);
            *nis = innovation * innovation / (ekf->covariance[4 * k] + noise);
        } else {
            status = ekf_derived_update(ekf, landmark, bearing, noise, bearings, covariance, &gated_out);
            *nis = cpy_nis(ekf, ekf->sensor_pose, ekf->jacobian, ekf->covariance, landmark, bearing, noise);
        }
        if (status != ANGLESTATE_OK || gated_out || !ekf_all_finite(bearings, 3) || !ekf_all_finite(covariance, 9)) {
            return ekf_update(ekf, landmark, bearing, noise, accepted);
        }
        if (!cpy_still_psd(covariance)) {
            return CPY_INDEFINITE;
        }
        if (ekf_angular_ok(ekf, bearings, covariance, &t)) {
            return ekf_update(ekf, landmark, bearing, noise, accepted);
        }
    }
    status = ekf_pose_update(ekf, ekf->sensor_pose, ekf->sensor_covariance, landmark, bearing, noise, next,
                             next_covariance, &gated_out);
    if (status == ANGLESTATE_OK) {
        *nis = cpy_nis(ekf, ekf->sensor_pose, 0, ekf->sensor_covariance, landmark, bearing, noise);
        if (!gated_out && (!cpy_still_psd(next_covariance) || !cpy_commit_pose_ok(ekf, next, next_covariance))) {
            return CPY_INDEFINITE;
        }
    }
    return ekf_update(ekf, landmark, bearing, noise, accepted);
}
"""


class CBackendError(RuntimeError):
    """backend="c" cannot be used: no C compiler, or the library did not build or load."""


def cache_root():
    """The cache folder, as derive/cache.py's (not created)."""
    explicit = os.environ.get(ENVIRONMENT_VARIABLE)
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "anglestate"


def compiler():
    """The compiler command as a list ($CC, else cc), or None when there is none."""
    explicit = os.environ.get("CC")
    if explicit:
        command = shlex.split(explicit)
        path = shutil.which(command[0]) if command else None
        return [path, *command[1:]] if path else None
    path = shutil.which("cc")
    return [path] if path else None


def sources():
    """The C translation units of the library (the shim includes the angular filter's)."""
    return [RUNTIME_C / "anglestate_pose_filter.c", *sorted(GENERATED_C.glob("*.c"))]


def _inputs():
    """Every file whose bytes the library depends on."""
    files = [*RUNTIME_C.glob("*.c"), *RUNTIME_C.glob("*.h"), *GENERATED_C.glob("*.c"), *GENERATED_C.glob("*.h")]
    return sorted(files, key=lambda p: (p.parent.name, p.name))


_VERSIONS = {}


def _compiler_version(command):
    key = tuple(command)
    if key not in _VERSIONS:
        try:
            result = subprocess.run([*command, "--version"], capture_output=True, text=True, timeout=60)
            _VERSIONS[key] = result.stdout + result.stderr
        except (OSError, subprocess.SubprocessError) as error:
            _VERSIONS[key] = f"unknown: {error}"
    return _VERSIONS[key]


def build_key(command, flags=FLAGS, extra=""):
    """The hex key of a build: the sources' names and bytes, the shim, the compiler and its
    --version, the flags (and ``extra``, for tests)."""
    digest = hashlib.sha256()
    digest.update(f"format {FORMAT}\0".encode())
    for path in _inputs():
        digest.update(f"{path.parent.name}/{path.name}\0".encode())
        digest.update(path.read_bytes())
        digest.update(b"\0")
    digest.update(SHIM.encode())
    digest.update("\0".join(command).encode() + b"\0" + _compiler_version(command).encode())
    digest.update("\0".join(flags).encode() + b"\0" + extra.encode())
    return digest.hexdigest()


def _file_digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _trusted(library, manifest, key):
    """True when the library's bytes match the manifest written for this key."""
    try:
        record = json.loads(manifest.read_text())
        return (
            record.get("format") == FORMAT
            and record.get("key") == key
            and record.get("sha256") == _file_digest(library)
        )
    except (OSError, ValueError, AttributeError):
        return False


def _build(command, flags, key, folder, library, manifest):
    folder.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=folder, prefix=".build-", suffix=".so")
    os.close(handle)
    temporary = Path(temporary)
    shim = temporary.with_suffix(".c")
    try:
        shim.write_text(SHIM)
        args = [
            *command,
            *flags,
            f'-DCPY_KEY="{key}"',
            f"-I{GENERATED_C}",
            f"-I{RUNTIME_C}",
            str(shim),
            *map(str, sources()),
            "-o",
            str(temporary),
            "-lm",
        ]
        try:
            result = subprocess.run(args, capture_output=True, text=True)
        except OSError as error:
            raise CBackendError(f'backend="c": the C compiler {command[0]} could not run: {error}') from None
        if result.returncode != 0:
            raise CBackendError(
                f'backend="c": building the C filters failed ({result.returncode}): {" ".join(args)}\n{result.stderr}'
            )
        record = {"format": FORMAT, "key": key, "sha256": _file_digest(temporary), "compiler": command}
        handle, temporary_manifest = tempfile.mkstemp(dir=folder, prefix=".build-", suffix=".json")
        with os.fdopen(handle, "w") as stream:
            json.dump(record, stream)
        os.replace(temporary, library)
        os.replace(temporary_manifest, manifest)
    finally:
        for leftover in (temporary, shim):
            leftover.unlink(missing_ok=True)


def library_path(flags=FLAGS, extra="", folder=None):
    """Path of the built library for this compiler and these sources, built (atomically)
    when missing, corrupt or foreign. Raises CBackendError without a compiler or when the
    build fails."""
    command = compiler()
    if command is None:
        raise CBackendError(
            'backend="c" needs a C compiler: none found ($CC is not set and there is no cc on PATH); '
            'install one (gcc or clang) or use backend="python"'
        )
    key = build_key(command, flags, extra)
    folder = Path(folder) if folder is not None else cache_root() / "c"
    library = folder / f"libanglestate-{key[:32]}.so"
    manifest = folder / f"libanglestate-{key[:32]}.json"
    if not (library.exists() and _trusted(library, manifest, key)):
        _build(command, flags, key, folder, library, manifest)
        if not _trusted(library, manifest, key):
            raise CBackendError(f'backend="c": the library just built at {library} does not match its manifest')
    return library, key


_LOADED = {}


class _AngularStruct(ctypes.Structure):
    _fields_ = [
        ("count", ctypes.c_int),
        ("landmarks", ctypes.c_double * (2 * MAX_LANDMARKS)),
        ("basis", ctypes.c_int * 3),
        ("basis_landmarks", ctypes.c_double * 6),
        ("bearings", ctypes.c_double * 3),
        ("covariance", ctypes.c_double * 9),
        ("bearing_variance", ctypes.c_double),
        ("gate_threshold", ctypes.c_double),
        ("epsilon", ctypes.c_double),
        ("singular_threshold", ctypes.c_double),
        ("mode", ctypes.c_int),
        ("sensor_pose", ctypes.c_double * 3),
        ("sensor_covariance", ctypes.c_double * 9),
        ("jacobian", ctypes.c_double * 9),
        ("circle", ctypes.c_double * 5),
        ("margin_enter", ctypes.c_double),
        ("margin_leave", ctypes.c_double),
        ("mount", ctypes.c_double * 3),
        ("mounted", ctypes.c_int),
        ("switches", ctypes.c_long),
    ]


class _PoseStruct(ctypes.Structure):
    _fields_ = [
        ("count", ctypes.c_int),
        ("landmarks", ctypes.c_double * (2 * MAX_LANDMARKS)),
        ("pose", ctypes.c_double * 3),
        ("covariance", ctypes.c_double * 9),
        ("bearing_variance", ctypes.c_double),
        ("gate_threshold", ctypes.c_double),
        ("mount", ctypes.c_double * 3),
        ("mounted", ctypes.c_int),
        ("last_nis", ctypes.c_double),
    ]


def load(flags=FLAGS, extra="", folder=None):
    """The loaded library (ctypes.CDLL, argtypes set), built first if need be. Looked up
    once per process for the same arguments, $CC and cache folder: a filter's construction
    then costs no hashing (a source edited while a process runs takes effect in the next)."""
    lookup = (tuple(flags), extra, folder, os.environ.get("CC"), str(cache_root()))
    lib = _LOADED.get(lookup)
    if lib is not None:
        return lib
    path, key = library_path(flags, extra, folder)
    lib = _LOADED.get(path)
    if lib is not None:
        _LOADED[lookup] = lib
        return lib
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as error:
        raise CBackendError(f'backend="c": the built library {path} does not load: {error}') from None
    lib.anglestate_cpy_key.restype = ctypes.c_char_p
    lib.anglestate_cpy_key.argtypes = []
    if lib.anglestate_cpy_key().decode() != key:
        raise CBackendError(f'backend="c": the library at {path} was built for another key')
    p, d, i, v = ctypes.POINTER(ctypes.c_double), ctypes.c_double, ctypes.c_int, ctypes.c_void_p
    ip = ctypes.POINTER(ctypes.c_int)
    for name, argtypes in {
        "anglestate_angular_ekf_init": [v, i, p, p, p, d, d, d, p],
        "anglestate_angular_ekf_set_circle_margin": [v, d, d],
        "anglestate_angular_ekf_pose": [v, p, p],
        "anglestate_cpy_angular_predict": [v, p, p],
        "anglestate_cpy_angular_update": [v, i, d, d, ip, p],
        "anglestate_pose_ekf_init": [v, i, p, p, p, d, d, p],
        "anglestate_pose_ekf_predict": [v, p, p],
        "anglestate_pose_ekf_update_variance": [v, i, d, d, ip],
        "anglestate_pose_ekf_pose": [v, p, p],
    }.items():
        function = getattr(lib, name)
        function.argtypes, function.restype = argtypes, ctypes.c_int
    for name in ("anglestate_angular_ekf_size", "anglestate_pose_ekf_size"):
        getattr(lib, name).restype = ctypes.c_size_t
    if lib.anglestate_angular_ekf_size() != ctypes.sizeof(_AngularStruct) or lib.anglestate_pose_ekf_size() != (
        ctypes.sizeof(_PoseStruct)
    ):
        raise CBackendError(f'backend="c": the library at {path} has another struct layout than this module')
    _LOADED[path] = _LOADED[lookup] = lib
    return lib


def _step_function(lib, name):
    """A separate function object without argtypes, for the per-step calls: ctypes then
    passes the pre-made byref(struct), arrays and c_double objects as they are, which
    measured about half the cost of a call with argtypes (docs/c-backend.md)."""
    function = lib[name]
    function.restype = ctypes.c_int
    return function


def available():
    """True when the C backend builds and loads here."""
    try:
        load()
    except CBackendError:
        return False
    return True


def _doubles(values):
    values = [float(v) for v in np.asarray(values, dtype=float).ravel()]
    return (ctypes.c_double * len(values))(*values)


def _view(struct, field, count):
    """A float64 NumPy view of a struct field (no copy)."""
    return np.frombuffer(struct, dtype=np.float64, count=count, offset=getattr(type(struct), field).offset)


_FLOAT64 = np.dtype(np.float64)


def _load_predict_arguments(ekf, delta, delta_covariance):
    """Check delta and delta_covariance as the Python filter does and put them in the
    filter's ctypes arrays. Two shortcuts, neither changing what is accepted: a float64
    (3,) delta is copied as it is, since the C refuses exactly what Python's _delta_floats
    does (a non-finite entry, |Δψ| beyond MAX_ANGLE; the mirror then names it); and a
    float64 delta_covariance with the bytes of the last one accepted is not checked again."""
    py = ekf._py
    if type(delta) is np.ndarray and delta.dtype == _FLOAT64 and delta.shape == (3,):
        ekf._delta_view[:] = delta
    else:
        buffer = ekf._delta
        buffer[0], buffer[1], buffer[2] = py._delta_floats(delta)
    key = None
    if type(delta_covariance) is np.ndarray and delta_covariance.dtype == _FLOAT64:
        key = (delta_covariance.shape, delta_covariance.tobytes())
        if key == ekf._sigma_key:
            return
    try:
        flat = py._sigma_floats(delta_covariance)
    except ValueError:
        py._delta_floats(delta)  # Python checks delta first: its error comes first
        raise
    ekf._sigma[:] = flat
    ekf._sigma_key = key


def _load_checked_floats(ekf, delta, sigma):
    """Put arguments already checked (Python floats: 3 of delta, 9 of Σ_Δ) in the filter's
    ctypes arrays, for _predict_floats."""
    buffer = ekf._delta
    buffer[0], buffer[1], buffer[2] = delta
    ekf._sigma[:] = sigma
    ekf._sigma_key = None


def _unexpected(what, status):
    error = SingularGeometryError if status == ERR_SINGULAR else ValueError
    return error(
        f"{what}: the C filter refused the step ({STATUS_NAMES.get(status, status)}) where the Python filter "
        "does not; the filter is unchanged"
    )


def _adopt(c_filter, py):
    """Take the checked arguments of the Python mirror ``py`` onto the C-backed filter;
    the library. At most MAX_LANDMARKS landmarks (the C struct's capacity)."""
    count = len(py.landmarks)
    if count > MAX_LANDMARKS:
        raise ValueError(f'backend="c" takes at most {MAX_LANDMARKS} landmarks, got {count}')
    lib = load()
    c_filter._py = py
    c_filter.backend = "c"
    c_filter.landmarks, c_filter.mount, c_filter.landmark_ids = py.landmarks, py.mount, py.landmark_ids
    c_filter.bearing_variance, c_filter.gate_probability = py.bearing_variance, py.gate_probability
    c_filter.epsilon = py.epsilon
    return lib


class _CPredict:
    """The prediction of both C-backed filters: the arguments into the filter's ctypes
    arrays, one C step; a step the C refuses is run on the Python mirror (``_py``, the
    filter's Python class), which raises what the Python filter raises."""

    def predict(self, delta, delta_covariance):
        _load_predict_arguments(self, delta, delta_covariance)
        status = self._predict(self._ref, self._delta, self._sigma)
        if status:
            self._refused("predict", status, lambda f: type(f).predict(f, delta, delta_covariance))

    def _predict_floats(self, delta, sigma):
        _load_checked_floats(self, delta, sigma)
        status = self._predict(self._ref, self._delta, self._sigma)
        if status:
            self._refused("predict", status, lambda f: type(f)._predict_floats(f, delta, sigma))


class CAngularStateEKF(_CPredict, AngularStateEKF):
    """AngularStateEKF on the C filter (runtime/c/anglestate_angular_ekf.c): the same
    arguments, calls, results (to rounding) and errors. Made by ``AngularStateEKF(...,
    backend="c")``; at most ANGLESTATE_MAX_LANDMARKS (32) landmarks."""

    def __init__(
        self,
        landmarks,
        pose,
        pose_covariance,
        bearing_sigma,
        *,
        mount=ZERO_MOUNT,
        gate_probability=None,
        epsilon=DEFAULT_EPSILON,
        landmark_ids=None,
        circle_margin=DEFAULT_CIRCLE_MARGIN,
        backend="c",
    ):
        # The Python filter checks every argument (its messages) and is the mirror that
        # names a refused step's fault.
        py = AngularStateEKF(
            landmarks,
            pose,
            pose_covariance,
            bearing_sigma,
            mount=mount,
            gate_probability=gate_probability,
            epsilon=epsilon,
            landmark_ids=landmark_ids,
            circle_margin=circle_margin,
        )
        lib = _adopt(self, py)
        self.circle_margin = py.circle_margin
        self.last_nis = None
        self._state = _AngularStruct()
        self._address = ctypes.addressof(self._state)
        start = py._start_pose(pose)
        covariance = _covariance("pose_covariance", pose_covariance, 3)
        status = lib.anglestate_angular_ekf_init(
            self._address,
            len(py.landmarks),
            _doubles(py.landmarks),
            _doubles(start),
            _doubles(covariance),
            _sigma_of(bearing_sigma),
            0.0 if py._gate is None else float(py._gate),
            float(py.epsilon),
            _doubles(py.mount),
        )
        if status != OK:
            raise _unexpected("init", status)
        status = lib.anglestate_angular_ekf_set_circle_margin(self._address, *map(float, py.circle_margin))
        if status != OK:
            raise _unexpected("init", status)
        self._predict = _step_function(lib, "anglestate_cpy_angular_predict")
        self._update = _step_function(lib, "anglestate_cpy_angular_update")
        self._pose_call = _step_function(lib, "anglestate_angular_ekf_pose")
        self._ref = ctypes.byref(self._state)
        self._z, self._noise = ctypes.c_double(), ctypes.c_double()
        self._delta = (ctypes.c_double * 3)()
        self._sigma = (ctypes.c_double * 9)()
        self._delta_view = np.frombuffer(self._delta, dtype=np.float64)
        self._sigma_key = None
        self._accepted = ctypes.c_int()
        self._nis = ctypes.c_double()
        self._accepted_ref, self._nis_ref = ctypes.byref(self._accepted), ctypes.byref(self._nis)
        self._pose_out = (ctypes.c_double * 3)()
        self._covariance_out = (ctypes.c_double * 9)()
        self._pose_view = np.frombuffer(self._pose_out, dtype=np.float64)
        self._covariance_view = np.frombuffer(self._covariance_out, dtype=np.float64).reshape(3, 3)
        self._bearings_view = _view(self._state, "bearings", 3)
        self._bearing_covariance_view = _view(self._state, "covariance", 9).reshape(3, 3)
        self._sensor_pose_view = _view(self._state, "sensor_pose", 3)
        self._sensor_covariance_view = _view(self._state, "sensor_covariance", 9).reshape(3, 3)
        self._sync_mirror()
        if py.mode != self.mode or py.basis != self.basis:
            raise _unexpected("init", ERR_ARGUMENT)

    def __reduce_ex__(self, protocol):
        raise TypeError(
            f'a backend="c" {type(self).__mro__[1].__name__} cannot be copied or pickled (its state is a '
            'ctypes struct); build another one, or use backend="python"'
        )

    # ---- the mirror: the Python filter set to the C state, to name a refusal --------------

    def _sync_mirror(self):
        py, state = self._py, self._state
        py._set_basis(tuple(state.basis))
        py._bearings = self._bearings_view.copy()
        py._covariance = self._bearing_covariance_view.copy()
        py.switches = int(state.switches)
        if state.mode:
            py._mode, py._pose, py._pose_covariance = (
                POSE_MODE,
                self._sensor_pose_view.copy(),
                self._sensor_covariance_view.copy(),
            )
        else:
            py._mode, py._pose, py._pose_covariance = BEARING_MODE, None, None
        py.last_nis = self.last_nis

    def _refused(self, what, status, call):
        self._sync_mirror()
        call(self._py)  # raises what the Python filter raises from this state
        raise _unexpected(what, status)

    # ---- the steps ----------------------------------------------------------------------

    def update(self, landmark, bearing, sigma=None):
        py = self._py
        i = py._landmark_index(landmark)
        z = py._bearing(bearing)
        self._noise.value = py._detection_variance(sigma)
        self._z.value = z
        status = self._update(self._ref, i, self._z, self._noise, self._accepted_ref, self._nis_ref)
        if status:
            self._refused("update", status, lambda f: AngularStateEKF.update(f, landmark, bearing, sigma))
        self.last_nis = self._nis.value
        return self._accepted.value == 1

    def pose_and_covariance(self):
        self._pose_call(self._ref, self._pose_out, self._covariance_out)
        return self._pose_view.copy(), self._covariance_view.copy()

    @property
    def pose(self):
        self._pose_call(self._ref, self._pose_out, None)
        return self._pose_view.copy()

    @property
    def pose_covariance(self):
        self._pose_call(self._ref, None, self._covariance_out)
        return self._covariance_view.copy()

    @property
    def bearings(self):
        return self._bearings_view.copy()

    @property
    def bearing_covariance(self):
        return self._bearing_covariance_view.copy()

    @property
    def basis(self):
        return tuple(self._state.basis)

    @property
    def mode(self):
        return POSE_MODE if self._state.mode else BEARING_MODE

    @property
    def degraded(self):
        return bool(self._state.mode)

    @property
    def switches(self):
        return int(self._state.switches)


def _sigma_of(bearing_sigma):
    """bearing_sigma as the float the Python filter squared (its checks passed)."""
    return float(positive_scalar("bearing_sigma", bearing_sigma))


class CPoseEKF(_CPredict, PoseEKF):
    """PoseEKF on the C pose EKF (runtime/c/anglestate_pose_filter.c): the same arguments,
    calls, results (to rounding) and errors. Made by ``PoseEKF(..., backend="c")``; at most
    ANGLESTATE_MAX_LANDMARKS (32) landmarks."""

    def __init__(
        self,
        landmarks,
        pose,
        pose_covariance,
        bearing_sigma,
        *,
        mount=ZERO_MOUNT,
        gate_probability=None,
        epsilon=DEFAULT_EPSILON,
        landmark_ids=None,
        backend="c",
    ):
        py = PoseEKF(
            landmarks,
            pose,
            pose_covariance,
            bearing_sigma,
            mount=mount,
            gate_probability=gate_probability,
            epsilon=epsilon,
            landmark_ids=landmark_ids,
        )
        lib = _adopt(self, py)
        self._state = _PoseStruct()
        self._address = ctypes.addressof(self._state)
        status = lib.anglestate_pose_ekf_init(
            self._address,
            len(py.landmarks),
            _doubles(py.landmarks),
            _doubles(py._pose),
            _doubles(py._covariance),
            _sigma_of(bearing_sigma),
            0.0 if py._gate is None else float(py._gate),
            _doubles(py.mount),
        )
        if status != OK:
            raise _unexpected("init", status)
        self._predict = _step_function(lib, "anglestate_pose_ekf_predict")
        self._update = _step_function(lib, "anglestate_pose_ekf_update_variance")
        self._ref = ctypes.byref(self._state)
        self._z, self._noise = ctypes.c_double(), ctypes.c_double()
        self._delta = (ctypes.c_double * 3)()
        self._sigma = (ctypes.c_double * 9)()
        self._delta_view = np.frombuffer(self._delta, dtype=np.float64)
        self._sigma_key = None
        self._accepted = ctypes.c_int()
        self._accepted_ref = ctypes.byref(self._accepted)
        self._pose_view = _view(self._state, "pose", 3)
        self._covariance_view = _view(self._state, "covariance", 9).reshape(3, 3)
        self._updated = False

    def __reduce_ex__(self, protocol):
        raise TypeError(
            f'a backend="c" {type(self).__mro__[1].__name__} cannot be copied or pickled (its state is a '
            'ctypes struct); build another one, or use backend="python"'
        )

    @property
    def last_nis(self):
        return float(self._state.last_nis) if self._updated else None

    @last_nis.setter
    def last_nis(self, value):  # PoseEKF's attribute; the C keeps it
        pass

    def _refused(self, what, status, call):
        py = self._py
        py._pose, py._covariance = self._pose_view.copy(), self._covariance_view.copy()
        call(py)
        raise _unexpected(what, status)

    def update(self, landmark, bearing, sigma=None):
        py = self._py
        i = py._landmark_index(landmark)
        z = py._bearing(bearing)
        self._noise.value = py._detection_variance(sigma)
        self._z.value = z
        status = self._update(self._ref, i, self._z, self._noise, self._accepted_ref)
        if status:
            self._refused("update", status, lambda f: PoseEKF.update(f, landmark, bearing, sigma))
        self._updated = True
        return self._accepted.value == 1

    @property
    def pose(self):
        return self._pose_view.copy()

    @property
    def pose_covariance(self):
        return self._covariance_view.copy()

    def pose_and_covariance(self):
        return self._pose_view.copy(), self._covariance_view.copy()
