"""Faster evaluation of the validated step with the same numbers: a lane interpreter of
CasADi ``SX`` instruction lists, compiled straight-line steps, and a disk cache.

The validated step (:class:`verimpc.validated.integrator.StepFunction`) is one
``casadi.Function`` of about 15 000 (the boat) to 110 000 (the boat's station-keeping
closed loop) scalar instructions; CasADi's virtual machine executes them at 4-9 ns each.

* **Straight-line C, one tube.**  :func:`compile_function` generates C for the function
  with CasADi's own code generator (one C statement per instruction of the same list),
  compiles it with :data:`STEP_FLAGS` and loads it as a ``casadi.external``: about 4 times
  faster than the VM for the boat's step (15 us against 58 us CPU here).  Beyond
  :data:`MAX_COMPILED_INSTRUCTIONS` it is not used: the code of the closed loop (1.6 MB)
  streams through the instruction cache once per call and runs no faster than the VM,
  and gcc needs 90 s and 2.4 GB to compile it.
* **Lanes, many tubes.**  :class:`Program` runs the *same instruction list* in a small C
  interpreter (:data:`SOURCE`) over ``N`` independent evaluations at once (the cells of an
  invariance certificate): every instruction is applied to ``N`` contiguous lanes, so the
  dispatch is paid once per instruction — about 5 times faster per evaluation than the VM
  for 16 or more lanes.  The interpreter is independent of the model: compiled once per
  machine (:data:`FLAGS`) and loaded with :mod:`ctypes`.
* **Disk cache.**  Under ``$VERIMPC_CACHE/validated`` (default
  ``~/.cache/verimpc/validated``), keyed by SHA-256 hashes: the interpreter (of its
  source, compiler and flags), the compiled steps (of the serialised function, CasADi's
  version, compiler and flags) and the built step functions themselves
  (:func:`load_step` / :func:`store_step`: of the embedding graph, the source of the
  modules that build the step, CasADi's version; only builds of :data:`STORE_AFTER`
  seconds or more, pruned to :data:`CACHE_BYTES` least recently used first;
  ``VERIMPC_VALIDATED_CACHE=0`` switches it off).  Files are published atomically
  (concurrent processes never load a partial file).

Identical results
-----------------
Every instruction is one IEEE-754 binary64 operation, with the definition CasADi's
virtual machine uses (``casadi/core/calculus.hpp``: ``f = x + y``, ``f = 2.*x``,
``f = 1./x``, ``f = x*x``, ``fmin``, ``fmax``, ``fabs``, ``x==0 ? 0 : y``, ``sign``, the C
library's ``sin``, ``exp``, ... — the same glibc functions the virtual machine calls).
The compiler flags forbid every value-changing transformation: ``-fno-fast-math``
(no reassociation, no finite-math or reciprocal shortcuts) and ``-ffp-contract=off`` (no
fused multiply-add).  Round-to-nearest is the default mode of both.  So for every input
the interpreter and the compiled code return the same binary64 numbers as the virtual
machine, bit for bit (NaN payloads aside; a NaN only ever poisons a step, see
:mod:`.interval`), and the error model of :mod:`.interval` — hence the rigour of the
validated tube — is unchanged.  ``tests/test_validated.py`` checks the identity on the
case studies' step functions, on random instruction lists with adversarial inputs
(``nan``, infinities, signed zeros, subnormals) drawn by hypothesis, and on whole tubes.

Engines and fallback
--------------------
:func:`engine` is ``"auto"`` (default: lanes for batches; straight-line code compiled in a
background thread once a step function has served
:data:`~verimpc.validated.integrator.COMPILE_AFTER` evaluations, the VM serving until the
library is loaded), ``"c"`` (the same, compiling at first use: for benchmarks) or
``"vm"`` (CasADi's virtual machine only, the former path), set by :func:`use_engine` or
``VERIMPC_VALIDATED_ENGINE``.  Without a C compiler, when compiling fails (logged), or
for an instruction the interpreter does not know, the VM is used — the same numbers,
only slower.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import hashlib
import logging
import math
import os
import platform
import shutil
import subprocess
import tempfile
import threading
from collections.abc import Iterator
from contextvars import ContextVar
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

__all__ = [
    "Program",
    "program",
    "use_engine",
    "engine",
    "library",
    "compiled_function",
    "compile_function",
    "start_compile",
    "CompileJob",
    "load_step",
    "store_step",
    "SOURCE",
    "FLAGS",
    "ENGINES",
    "MAX_COMPILED_INSTRUCTIONS",
]

logger = logging.getLogger("verimpc.validated")

#: Engines: ``"auto"`` (the C interpreter when it can be built, else the VM), ``"c"``
#: (the same; a failure to build is logged), ``"vm"`` (CasADi's virtual machine).
ENGINES = ("auto", "c", "vm")
_ENGINE: ContextVar[str | None] = ContextVar("verimpc_validated_engine", default=None)

#: Compiler flags (besides ``-fPIC -shared``): no value-changing optimisation.
FLAGS = ("-O2", "-fno-fast-math", "-ffp-contract=off", "-fno-strict-aliasing")
#: Flags of the straight-line code of one step function (``-O1``: gcc's time and memory
#: grow fast with the size of one function; the code is no faster at ``-O2``).
STEP_FLAGS = ("-O1", "-fno-fast-math", "-ffp-contract=off")
#: Step functions with more instructions are not compiled to straight-line code (it runs
#: no faster than the interpreter then; see the module docstring); they use lanes.
MAX_COMPILED_INSTRUCTIONS = 50_000

# The interpreter's operation codes, in the order of the C switch below.
_OPS = [
    "INPUT", "OUTPUT", "CONST", "ASSIGN", "ADD", "SUB", "MUL", "DIV", "NEG", "TWICE", "SQ", "INV",
    "FABS", "FMIN", "FMAX", "LT", "LE", "EQ", "NE", "NOT", "AND", "OR", "IF_ELSE_ZERO", "SIGN",
    "SQRT", "EXP", "LOG", "SIN", "COS", "TAN", "ATAN", "TANH", "SINH", "COSH", "ASINH", "ERF",
    "EXPM1", "LOG1P", "FLOOR", "CEIL", "POW", "CONSTPOW", "HYPOT",
]  # fmt: skip
_CODE = {getattr(ca, "OP_" + name): k for k, name in enumerate(_OPS)}

SOURCE = r"""
/* verimpc.validated.native: lane interpreter of a CasADi SX instruction list.
   Each instruction is 4 int32: op, a, b, c (meaning per op below); registers hold N lanes
   (register r, lane k at w[r*N + k]).  Definitions as in casadi/core/calculus.hpp. */
#include <math.h>
#include <stdint.h>

static double vi_sign(double x) { return x < 0 ? -1 : x > 0 ? 1 : x; }

#define LOOP1(EXPR) { double* f = w + (int64_t)c[1] * N; const double* x = w + (int64_t)c[2] * N; \
    for (int64_t k = 0; k < N; ++k) f[k] = (EXPR); } break;
#define LOOP2(EXPR) { double* f = w + (int64_t)c[1] * N; const double* x = w + (int64_t)c[2] * N; \
    const double* y = w + (int64_t)c[3] * N; for (int64_t k = 0; k < N; ++k) f[k] = (EXPR); } break;

int vi_eval(int64_t n_instr, const int32_t* code, const double* consts, int64_t N,
            const double* in, double* out, double* w)
{
  for (int64_t i = 0; i < n_instr; ++i) {
    const int32_t* c = code + 4 * i;
    switch (c[0]) {
      case 0: { /* INPUT: w[a] = in[nz b] */
        double* f = w + (int64_t)c[1] * N; const double* s = in + (int64_t)c[2] * N;
        for (int64_t k = 0; k < N; ++k) f[k] = s[k]; } break;
      case 1: { /* OUTPUT: out[nz b] = w[a] */
        double* d = out + (int64_t)c[2] * N; const double* s = w + (int64_t)c[1] * N;
        for (int64_t k = 0; k < N; ++k) d[k] = s[k]; } break;
      case 2: { /* CONST: w[a] = consts[b] */
        double* f = w + (int64_t)c[1] * N; const double v = consts[c[2]];
        for (int64_t k = 0; k < N; ++k) f[k] = v; } break;
      case 3: LOOP1(x[k])
      case 4: LOOP2(x[k] + y[k])
      case 5: LOOP2(x[k] - y[k])
      case 6: LOOP2(x[k] * y[k])
      case 7: LOOP2(x[k] / y[k])
      case 8: LOOP1(-x[k])
      case 9: LOOP1(2. * x[k])
      case 10: LOOP1(x[k] * x[k])
      case 11: LOOP1(1. / x[k])
      case 12: LOOP1(fabs(x[k]))
      case 13: LOOP2(fmin(x[k], y[k]))
      case 14: LOOP2(fmax(x[k], y[k]))
      case 15: LOOP2(x[k] < y[k])
      case 16: LOOP2(x[k] <= y[k])
      case 17: LOOP2(x[k] == y[k])
      case 18: LOOP2(x[k] != y[k])
      case 19: LOOP1(!x[k])
      case 20: LOOP2(x[k] && y[k])
      case 21: LOOP2(x[k] || y[k])
      case 22: LOOP2(x[k] == 0 ? 0 : y[k])
      case 23: LOOP1(vi_sign(x[k]))
      case 24: LOOP1(sqrt(x[k]))
      case 25: LOOP1(exp(x[k]))
      case 26: LOOP1(log(x[k]))
      case 27: LOOP1(sin(x[k]))
      case 28: LOOP1(cos(x[k]))
      case 29: LOOP1(tan(x[k]))
      case 30: LOOP1(atan(x[k]))
      case 31: LOOP1(tanh(x[k]))
      case 32: LOOP1(sinh(x[k]))
      case 33: LOOP1(cosh(x[k]))
      case 34: LOOP1(asinh(x[k]))
      case 35: LOOP1(erf(x[k]))
      case 36: LOOP1(expm1(x[k]))
      case 37: LOOP1(log1p(x[k]))
      case 38: LOOP1(floor(x[k]))
      case 39: LOOP1(ceil(x[k]))
      case 40: LOOP2(pow(x[k], y[k]))
      case 41: LOOP2(pow(x[k], y[k]))
      case 42: LOOP2(hypot(x[k], y[k]))
      default: return (int)(i + 1);
    }
  }
  return 0;
}
"""


def find_compiler() -> str | None:
    """``$CC`` or the first of ``cc``, ``gcc``, ``clang`` on the PATH."""
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name:
            found = shutil.which(name)
            if found:
                return found
    return None


def cache_dir() -> Path:
    """``$VERIMPC_CACHE/validated`` or ``~/.cache/verimpc/validated``."""
    env = os.environ.get("VERIMPC_CACHE")
    return (Path(env) if env else Path.home() / ".cache" / "verimpc") / "validated"


_LIB: Any = None
_LIB_ERROR: str | None = None
_LIB_LOCK = threading.Lock()


def library() -> Any:
    """The loaded interpreter (``ctypes`` function ``vi_eval``), or None (see
    :func:`library_error`); built and cached on the first call."""
    global _LIB, _LIB_ERROR
    with _LIB_LOCK:
        if _LIB is None and _LIB_ERROR is None:
            try:
                _LIB = _load()
            except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
                _LIB_ERROR = str(exc)
                logger.warning("the validated C interpreter is not available (%s): CasADi's VM is used", exc)
        return _LIB


def library_error() -> str | None:
    """Why :func:`library` returned None (None if it did not)."""
    return _LIB_ERROR


def _load() -> Any:
    cc = find_compiler()
    if cc is None:
        raise RuntimeError("no C compiler found")
    key = hashlib.sha256(
        "\n".join([SOURCE, os.path.basename(cc), *FLAGS, platform.machine(), platform.system()]).encode()
    ).hexdigest()[:24]
    directory = cache_dir()
    path = directory / f"vinterp_{key}.so"
    if not path.exists():
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix="verimpc_vi_") as tmp:
            src = Path(tmp) / "vinterp.c"
            src.write_text(SOURCE)
            out = Path(tmp) / "vinterp.so"
            cmd = [cc, "-fPIC", "-shared", *FLAGS, str(src), "-o", str(out), "-lm"]
            proc = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=120)
            if proc.returncode != 0:
                raise RuntimeError(f"{' '.join(cmd)} failed: {proc.stderr.strip()[:400]}")
            staged = directory / f".vinterp_{key}.{os.getpid()}.so"
            shutil.copyfile(out, staged)
            os.replace(staged, path)  # atomic: concurrent builders never load a partial file
        logger.info("compiled the validated C interpreter: %s", path)
    lib = ctypes.CDLL(str(path))
    fn = lib.vi_eval
    fn.restype = ctypes.c_int
    ptr = ctypes.c_void_p
    fn.argtypes = (ctypes.c_int64, ptr, ptr, ctypes.c_int64, ptr, ptr, ptr)
    return fn


def engine() -> str:
    """The engine in force: :func:`use_engine`'s, else ``$VERIMPC_VALIDATED_ENGINE``, else
    ``"auto"``."""
    name = _ENGINE.get()
    if name is None:
        name = os.environ.get("VERIMPC_VALIDATED_ENGINE", "auto").strip().lower() or "auto"
        if name not in ENGINES:
            raise ValueError(f"VERIMPC_VALIDATED_ENGINE must be one of {ENGINES}, got {name!r}")
    return name


@contextlib.contextmanager
def use_engine(name: str) -> Iterator[None]:
    """Within this context validated steps built or evaluated use engine ``name``
    (``"auto"``, ``"c"`` or ``"vm"``; e.g. ``"vm"`` to time the former path)."""
    if name not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {name!r}")
    token = _ENGINE.set(name)
    try:
        yield
    finally:
        _ENGINE.reset(token)


class Program:
    """The instruction list of one ``casadi.Function`` (one dense input vector, one dense
    output vector), ready for the interpreter.

    Parameters
    ----------
    function : casadi.Function
        An ``SXFunction`` with one input and one output, both dense column vectors.

    Raises
    ------
    ValueError
        If the function has another shape or an instruction the interpreter does not know.
    """

    def __init__(self, function: ca.Function) -> None:
        if not function.is_a("SXFunction") or function.n_in() != 1 or function.n_out() != 1:
            raise ValueError("Program needs an SXFunction with one input and one output")
        if not (function.sparsity_in(0).is_dense() and function.sparsity_out(0).is_dense()):
            raise ValueError("Program needs dense input and output vectors")
        self.n_in = int(function.nnz_in(0))
        self.n_out = int(function.nnz_out(0))
        self.sz_w = int(function.sz_w())
        n = function.n_instructions()
        code = np.zeros((n, 4), dtype=np.int32)
        consts: list[float] = []
        for k in range(n):
            op = function.instruction_id(k)
            if op not in _CODE:
                raise ValueError(f"instruction {k} has CasADi op {op}, which the interpreter does not know")
            ins = function.instruction_input(k)
            out = function.instruction_output(k)
            code[k, 0] = _CODE[op]
            if op == ca.OP_INPUT:
                code[k, 1], code[k, 2] = out[0], ins[1]
            elif op == ca.OP_OUTPUT:
                code[k, 1], code[k, 2] = ins[0], out[1]
            elif op == ca.OP_CONST:
                code[k, 1], code[k, 2] = out[0], len(consts)
                consts.append(float(function.instruction_constant(k)))
            else:
                code[k, 1] = out[0]
                code[k, 2] = ins[0]
                code[k, 3] = ins[1] if len(ins) > 1 and ins[1] >= 0 else ins[0]
        self.n_instructions = n
        self.code = code
        self.consts = np.array(consts if consts else [0.0], dtype=float)
        self._local = threading.local()

    def evaluate(self, inputs: np.ndarray) -> np.ndarray:
        """Outputs for inputs of shape ``(n_in,)`` (one evaluation) or ``(N, n_in)`` (N lanes):
        shape ``(n_out,)`` or ``(N, n_out)``.

        Raises
        ------
        RuntimeError
            If the interpreter is not available (see :func:`library`).
        """
        fn = library()
        if fn is None:
            raise RuntimeError(f"the validated C interpreter is not available: {library_error()}")
        x = np.asarray(inputs, dtype=float)
        single = x.ndim == 1
        X = np.atleast_2d(x)
        if X.shape[1] != self.n_in:
            raise ValueError(f"inputs must have {self.n_in} columns, got shape {x.shape}")
        N = X.shape[0]
        lanes_in = np.ascontiguousarray(X.T)  # (n_in, N): lane-contiguous registers
        out = np.zeros((self.n_out, N))
        work = np.empty(max(self.sz_w, 1) * max(N, 1))
        if N:
            rc = fn(
                self.n_instructions,
                self.code.ctypes.data,
                self.consts.ctypes.data,
                N,
                lanes_in.ctypes.data,
                out.ctypes.data,
                work.ctypes.data,
            )
            if rc:
                raise RuntimeError(f"the interpreter stopped at instruction {rc - 1}")  # pragma: no cover
        return out[:, 0].copy() if single else out.T.copy()

    def bind(self, inp: np.ndarray, res: np.ndarray) -> Any:
        """A call ``evaluate()`` that reads the ``(n_in,)`` array ``inp`` and writes the
        ``(n_out,)`` array ``res`` (both kept alive by the closure; one lane)."""
        fn = library()
        if fn is None:
            raise RuntimeError(f"the validated C interpreter is not available: {library_error()}")
        if inp.shape != (self.n_in,) or res.shape != (self.n_out,) or inp.dtype != float or res.dtype != float:
            raise ValueError("inp and res must be float arrays of shapes (n_in,) and (n_out,)")
        if not (inp.flags.c_contiguous and res.flags.c_contiguous):
            raise ValueError("inp and res must be contiguous")
        work = np.empty(max(self.sz_w, 1))
        args = (
            self.n_instructions,
            self.code.ctypes.data,
            self.consts.ctypes.data,
            1,
            inp.ctypes.data,
            res.ctypes.data,
            work.ctypes.data,
        )
        keep = (self.code, self.consts, inp, res, work)

        def evaluate() -> None:
            fn(*args)

        evaluate.keep = keep  # type: ignore[attr-defined]
        return evaluate


def program(function: ca.Function) -> Program | None:
    """A :class:`Program` of ``function`` when the engine in force can run it (module
    docstring), else None."""
    if engine() == "vm":
        return None
    try:
        prog = Program(function)
    except ValueError as exc:
        logger.info("validated step left to CasADi's VM: %s", exc)
        return None
    if library() is None:
        return None
    return prog


# ------------------------------------------------------------- straight-line code
_CHILDREN: set = set()


@atexit.register
def _stop_compilers() -> None:
    """A background compilation still running when the interpreter exits is stopped (its
    library is simply not cached)."""
    for child in list(_CHILDREN):
        with contextlib.suppress(OSError):
            child.kill()


def _step_key(function: ca.Function, cc: str) -> str:
    h = hashlib.sha256()
    h.update(str(getattr(ca, "__version__", "")).encode())
    h.update(" ".join([os.path.basename(cc), *STEP_FLAGS, platform.machine()]).encode())
    h.update(function.name().encode())
    h.update(function.serialize().encode())
    return h.hexdigest()[:24]


def _step_path(function: ca.Function) -> Path | None:
    cc = find_compiler()
    if cc is None:
        return None
    return cache_dir() / f"vstep_{_step_key(function, cc)}.so"


def compiled_function(function: ca.Function) -> ca.Function | None:
    """The compiled straight-line version of ``function`` if it is in the disk cache (a
    ``casadi.external`` with the same signature and values), else None."""
    if engine() == "vm" or function.n_instructions() > MAX_COMPILED_INSTRUCTIONS:
        return None
    path = _step_path(function)
    if path is None or not path.exists():
        return None
    try:
        return ca.external(function.name(), str(path))
    except RuntimeError as exc:  # pragma: no cover - a corrupt cache file
        logger.warning("loading %s failed (%s): CasADi's VM is used", path, exc)
        return None


def compile_function(function: ca.Function) -> ca.Function | None:
    """Generate C for ``function`` with CasADi's code generator (the same instruction list
    the VM runs, one C statement per instruction), compile it with :data:`STEP_FLAGS` into
    the disk cache and load it; None without a compiler, for a function larger than
    :data:`MAX_COMPILED_INSTRUCTIONS` or when compiling fails (logged)."""
    job = start_compile(function)
    if job is None:
        return None
    job.run()
    return job.load()


class CompileJob:
    """The compilation of one step function into the disk cache, in two halves: the C
    source is generated when the job is made (by CasADi, in the calling thread — CasADi's
    reference counts are not thread-safe), :meth:`run` only runs the compiler (any thread),
    :meth:`load` loads the library (in the thread that uses it)."""

    def __init__(self, function: ca.Function, cc: str, path: Path) -> None:
        self.name, self.path, self.cc = function.name(), path, cc
        self.n_instructions = function.n_instructions()
        self.ok = path.exists()
        self.finished = threading.Event()
        self._tmp: tempfile.TemporaryDirectory | None = None
        if self.ok:
            self.finished.set()
            return
        self._tmp = tempfile.TemporaryDirectory(prefix="verimpc_vs_")
        gen = ca.CodeGenerator("vstep.c", {"with_header": False})
        gen.add(function)
        gen.generate(self._tmp.name + os.sep)

    def run(self) -> None:
        """Compile (nothing to do when the library is cached); never raises (logged)."""
        if self.finished.is_set():
            return
        assert self._tmp is not None
        tmp = Path(self._tmp.name)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            out = tmp / "vstep.so"
            cmd = [self.cc, "-fPIC", "-shared", *STEP_FLAGS, str(tmp / "vstep.c"), "-o", str(out), "-lm"]
            child = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            _CHILDREN.add(child)
            try:
                _, err = child.communicate(timeout=900)
            finally:
                _CHILDREN.discard(child)
            if child.returncode != 0:
                raise RuntimeError(f"{' '.join(cmd)} failed: {err.strip()[:400]}")
            staged = self.path.parent / f".{self.path.name}.{os.getpid()}.{threading.get_ident()}"
            shutil.copyfile(out, staged)
            os.replace(staged, self.path)  # atomic: concurrent builders never load a partial file
            self.ok = True
            logger.info("compiled the validated step %s (%d instructions)", self.path.name, self.n_instructions)
        except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
            logger.warning("compiling the validated step failed (%s): CasADi's VM is used", exc)
        finally:
            self._tmp.cleanup()
            self.finished.set()

    def load(self) -> ca.Function | None:
        """The compiled function (after :meth:`run`), or None if compiling failed."""
        if not self.ok:
            return None
        try:
            return ca.external(self.name, str(self.path))
        except RuntimeError as exc:  # pragma: no cover - a corrupt cache file
            logger.warning("loading %s failed (%s): CasADi's VM is used", self.path, exc)
            return None


def start_compile(function: ca.Function) -> CompileJob | None:
    """A :class:`CompileJob` for ``function`` (source generated now), or None without a
    compiler, for a function larger than :data:`MAX_COMPILED_INSTRUCTIONS` or when the
    source cannot be generated."""
    if function.n_instructions() > MAX_COMPILED_INSTRUCTIONS:
        return None
    cc = find_compiler()
    if cc is None:
        return None
    try:
        return CompileJob(function, cc, cache_dir() / f"vstep_{_step_key(function, cc)}.so")
    except (OSError, RuntimeError) as exc:
        logger.warning("generating C for the validated step failed (%s): CasADi's VM is used", exc)
        return None


# ------------------------------------------------------------- step function cache
#: The modules the step function is built from (relative to this package): their source is
#: part of the cache key, so a change of the arithmetic never loads a stale function.
_SOURCES = (
    "interval.py",
    "taylor.py",
    "integrator.py",
    "graph.py",
    "native.py",
    "../backend.py",
    "../decomposition.py",
)


def _source_digest() -> bytes:
    """CasADi's version and the source of :data:`_SOURCES`, hashed."""
    h = hashlib.sha256()
    h.update(str(getattr(ca, "__version__", "")).encode())
    here = Path(__file__).parent
    for name in _SOURCES:
        h.update((here / name).read_bytes())
    return h.digest()


#: The sources as this process imported them (read once, at import: a file edited while
#: the process runs does not change the keys of the code it actually runs).
_SOURCE_DIGEST = _source_digest()


def graph_key(graph: Any) -> str:
    """A hash of everything the step function of ``graph`` is built from: the graph (its
    nodes, leaves and outputs), the source of the modules that build it (as imported), and
    CasADi's version.  Equal keys mean equal step functions: the key of the disk cache and
    of the in-memory cache of :func:`verimpc.validated.step_function`."""
    h = hashlib.sha256()
    h.update(_SOURCE_DIGEST)
    h.update(repr((graph.n, graph.m, graph.p, sorted(graph.D), graph.leaves, graph.leaf_output)).encode())
    h.update(repr(graph.outputs).encode())
    for node in graph.nodes:
        h.update(repr((node.op, node.args, repr(node.value))).encode())
    return h.hexdigest()[:32]


def _caching() -> bool:
    return os.environ.get("VERIMPC_VALIDATED_CACHE", "1").strip() not in ("0", "off", "no", "false")


def load_step(graph: Any, key: str | None = None) -> ca.Function | None:
    """The step function of ``graph`` from the disk cache (``casadi.Function.deserialize``
    of what :func:`store_step` wrote: the same function), or None.  Switched off by
    ``VERIMPC_VALIDATED_CACHE=0``.  ``key``: :func:`graph_key` of ``graph`` if known."""
    if not _caching():
        return None
    path = cache_dir() / f"step_{graph_key(graph) if key is None else key}.casadi"
    try:
        text = path.read_text()
        os.utime(path)  # recently used: pruned last (see store_step)
    except OSError:
        return None
    try:
        return ca.Function.deserialize(text)
    except RuntimeError as exc:  # pragma: no cover - a corrupt cache file
        logger.warning("ignoring the corrupt cache file %s (%s)", path, exc)
        return None


#: Step functions built faster than this (seconds) are not cached (small systems, e.g.
#: the random systems of the tests: rebuilding them is cheaper than keeping them).  Loading
#: one costs a few milliseconds: the wind multirotor's plan step (0.3 s to build) is kept.
STORE_AFTER = 0.1
#: Size cap of the cached step functions (bytes): beyond it the least recently used go.
CACHE_BYTES = 256 * 2**20


def store_step(graph: Any, function: ca.Function, build_time: float = math.inf, key: str | None = None) -> None:
    """Write the step function of ``graph`` to the disk cache (atomically; errors are
    logged, never raised) if its build took at least :data:`STORE_AFTER` seconds; then
    prune the cached step functions to :data:`CACHE_BYTES`, least recently used first
    (entries of older sources are never loaded again).  ``key``: :func:`graph_key` of
    ``graph`` if known."""
    if not _caching() or build_time < STORE_AFTER:
        return
    directory = cache_dir()
    path = directory / f"step_{graph_key(graph) if key is None else key}.casadi"
    try:
        directory.mkdir(parents=True, exist_ok=True)
        staged = directory / f".{path.name}.{os.getpid()}.{threading.get_ident()}"
        staged.write_text(function.serialize())
        os.replace(staged, path)
        entries = []
        for f in directory.glob("step_*.casadi"):
            with contextlib.suppress(OSError):
                st = f.stat()
                entries.append((st.st_mtime, st.st_size, f))
        total = sum(size for _, size, _ in entries)
        for _, size, f in sorted(entries, key=lambda e: e[0]):
            if total <= CACHE_BYTES:
                break
            if f != path:
                with contextlib.suppress(OSError):
                    f.unlink()
                    total -= size
    except OSError as exc:
        logger.warning("cannot cache the validated step in %s (%s)", path, exc)
