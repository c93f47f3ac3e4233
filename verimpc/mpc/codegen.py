"""Compile small CasADi functions to C, with an on-disk cache keyed by their content.

:func:`compile_functions` generates C code for a list of ``casadi.Function`` s (the block
functions of :class:`verimpc.mpc.assembly.BlockNLP` and their derivatives), compiles
it into one shared library with the system C compiler and returns ``casadi.external``
handles with the same names, signatures and values.  Every block function also gets
its reverse-mode derivative (``adj1_<name>``) in the library, which CasADi loads
automatically when it differentiates an external (Ipopt's multiplier computation does).

The library is stored under ``cache_dir`` (default ``~/.cache/verimpc/casadi``, or the
``VERIMPC_CACHE`` environment variable) with a name derived from a SHA-256 hash of the
serialised functions, the CasADi version, the compiler and its flags: building the same
model again (a new controller, another process, another run) loads the library in
milliseconds instead of compiling.  Without a C compiler, or when compilation fails, the
functions are returned unchanged (CasADi's virtual machine evaluates them) and a warning
is logged; results are identical either way, only speed differs.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import casadi as ca

__all__ = ["compile_functions", "find_compiler", "default_cache_dir", "CompileReport"]

log = logging.getLogger("verimpc.mpc.codegen")


def find_compiler() -> str | None:
    """The C compiler to use: ``$CC`` or the first of ``cc``, ``gcc``, ``clang`` on the PATH."""
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def default_cache_dir() -> Path:
    """``$VERIMPC_CACHE`` or ``~/.cache/verimpc/casadi``."""
    env = os.environ.get("VERIMPC_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "verimpc" / "casadi"


class CompileReport:
    """What :func:`compile_functions` did: ``status`` is ``"compiled"``, ``"cached"`` or
    ``"interpreted"`` (no compiler or a failure; see ``message``); ``compiler_peak_mb`` is
    the largest resident memory of a compiler process of this call (0 when nothing was
    compiled)."""

    def __init__(
        self, status: str, message: str, path: Path | None, seconds: float, compiler_peak_mb: float = 0.0
    ) -> None:
        self.status, self.message, self.path, self.seconds = status, message, path, seconds
        self.compiler_peak_mb = compiler_peak_mb

    def __repr__(self) -> str:
        return f"CompileReport({self.status!r}, {self.seconds:.2f} s, {self.path})"

    @classmethod
    def combine(cls, reports: Sequence[CompileReport]) -> CompileReport:
        """One report of several libraries: ``"interpreted"`` if any library is,
        else ``"compiled"`` if any was compiled, else ``"cached"``; the summed seconds,
        the largest compiler peak, the first library's path and every message."""
        if not reports:
            return cls("interpreted", "nothing to compile", None, 0.0)
        statuses = {r.status for r in reports}
        status = next(s for s in ("interpreted", "compiled", "cached") if s in statuses)
        return cls(
            status,
            "; ".join(r.message for r in reports),
            reports[0].path,
            sum(r.seconds for r in reports),
            max(r.compiler_peak_mb for r in reports),
        )


def _content_hash(
    functions: Sequence[ca.Function],
    extra: str,
    reverse: Sequence[str] = (),
    derived: Mapping[str, tuple[ca.Function, str]] | None = None,
    digests: Mapping[str, str] | None = None,
) -> str:
    """The cache key of a library: CasADi's version, the compiler and flags (``extra``),
    every function's name and serialisation, and the names of the functions whose reverse
    derivative is compiled too.

    Derivatives are not serialised: CasADi derives them deterministically from their base
    function (same version), so a derivative ``name`` in ``derived`` (``name -> (base,
    tag)``, ``tag`` naming how it was derived) is keyed by its base's serialisation and the
    tag.  Serialising the block derivatives (and building the reverse ones only to hash
    them) was most of a cache hit: 2.6 of 2.85 s for the icy vehicle's explore NLP (its
    pinning Hessian alone is a 22 MB serialisation).

    A function named in ``digests`` (``name -> structural key``, the keys of
    :class:`verimpc.mpc.assembly.FunctionCache`: a SHA-256 of the CasADi version, the
    options and the serialisation of the function's expressions) is keyed by that digest
    instead of its serialisation (the same function, already serialised once)."""
    derived = dict(derived or {})
    digests = dict(digests or {})
    h = hashlib.sha256()
    h.update(str(getattr(ca, "__version__", "")).encode())
    h.update(extra.encode())
    serialised: set[str] = set()

    def add(f: ca.Function) -> None:
        if f.name() not in serialised:
            serialised.add(f.name())
            h.update(f.name().encode())
            if f.name() in digests:
                h.update(f"digest:{digests[f.name()]}".encode())
            else:
                h.update(f.serialize().encode())

    for f in functions:
        if f.name() in derived:
            base, tag = derived[f.name()]
            add(base)
            h.update(f"{f.name()}<-{base.name()}:{tag}".encode())
        else:
            add(f)
    h.update(("reverse:" + ",".join(reverse)).encode())
    return h.hexdigest()[:24]


def compile_functions(
    functions: Sequence[ca.Function],
    *,
    name: str,
    cache_dir: str | os.PathLike | None = None,
    flags: Sequence[str] = ("-O1",),
    with_reverse: Sequence[ca.Function] = (),
    max_nodes: int | None = None,
    derived: Mapping[str, tuple[ca.Function, str]] | None = None,
    digests: Mapping[str, str] | None = None,
) -> tuple[dict[str, ca.Function], CompileReport]:
    """Compiled versions of ``functions`` (by name), or the originals if compiling is not
    possible.

    Parameters
    ----------
    functions : sequence of casadi.Function
        Functions with distinct names.
    name : str
        Stem of the library file.
    cache_dir : path, optional
        Where compiled libraries are kept (see the module docstring).
    flags : sequence of str
        Compiler flags (``-fPIC -shared`` are added).
    with_reverse : sequence of casadi.Function
        Functions among ``functions`` whose first-order reverse derivative is compiled too.
    derived : mapping, optional
        ``name -> (base, tag)`` for functions among ``functions`` that are derivatives of
        ``base`` (how: ``tag``); they are keyed by their base (see ``_content_hash``).
    digests : mapping, optional
        ``name -> structural key`` of functions among ``functions`` keyed by that key
        instead of their serialisation (see ``_content_hash``).
    max_nodes : int, optional
        Functions with more SX nodes than this are left to the interpreter (compile time
        and compiler memory grow faster than linearly with the size of a function; a few
        large derivative functions, e.g. the Hessian of a 2-D GP surrogate's samples,
        would otherwise dominate the build).

    Returns
    -------
    (dict, CompileReport)
        ``{name: function}`` for every input function.
    """
    start = time.perf_counter()
    originals = {f.name(): f for f in functions}
    if len(originals) != len(functions):
        raise ValueError("compile_functions needs functions with distinct names")

    def small(f: ca.Function) -> bool:
        return max_nodes is None or not f.is_a("SXFunction") or f.n_nodes() <= max_nodes

    functions = [f for f in functions if small(f)]
    with_reverse = [f for f in with_reverse if small(f) and f.name() in {g.name() for g in functions}]
    cc = find_compiler()
    if cc is None:
        log.warning("no C compiler found: the NLP functions are interpreted (slower, same results)")
        return originals, CompileReport("interpreted", "no C compiler found", None, time.perf_counter() - start)
    key = _content_hash(
        functions, " ".join([os.path.basename(cc), *flags]), [f.name() for f in with_reverse], derived, digests
    )
    directory = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    safe = "".join(ch if ch.isalnum() or ch in "_-" else "_" for ch in name)
    library = directory / f"{safe}_{key}.so"
    status = "cached"
    peak_mb = 0.0
    if not library.exists():
        try:
            directory.mkdir(parents=True, exist_ok=True)
            # the reverse derivatives are built only when they are compiled (not on a cache hit)
            all_fns = list(functions) + [f.reverse(1) for f in with_reverse]
            with tempfile.TemporaryDirectory(prefix="verimpc_cg_") as tmp:
                source = f"{safe}_{key}.c"
                gen = ca.CodeGenerator(source, {"with_header": False})
                for f in all_fns:
                    gen.add(f)
                gen.generate(tmp + os.sep)
                out = Path(tmp) / f"{safe}_{key}.so"
                cmd = [cc, "-fPIC", "-shared", *flags, str(Path(tmp) / source), "-o", str(out), "-lm"]
                proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
                peak_mb = _children_peak_mb()
                if proc.returncode != 0:
                    raise RuntimeError(f"{' '.join(cmd)} failed: {proc.stderr.strip()[:500]}")
                # atomic publish: concurrent builders of the same model never see a partial file
                staged = directory / f".{safe}_{key}.{os.getpid()}.so"
                shutil.copyfile(out, staged)
                os.replace(staged, library)
            status = "compiled"
        except (OSError, RuntimeError) as exc:
            log.warning("compiling %s failed (%s): the NLP functions are interpreted", name, exc)
            return originals, CompileReport("interpreted", str(exc), None, time.perf_counter() - start)
    try:
        compiled = dict(originals)
        compiled.update({f.name(): ca.external(f.name(), str(library)) for f in functions})
    except RuntimeError as exc:
        log.warning("loading %s failed (%s): the NLP functions are interpreted", library, exc)
        return originals, CompileReport("interpreted", str(exc), None, time.perf_counter() - start)
    seconds = time.perf_counter() - start
    log.info(
        "%s: %d of %d functions %s (%s) in %.2f s", name, len(functions), len(originals), status, library.name, seconds
    )
    return compiled, CompileReport(status, f"{status} {library}", library, seconds, peak_mb)


def _children_peak_mb() -> float:
    """Largest resident set of the waited-for child processes so far (MB; Linux reports KB)."""
    try:
        import resource

        return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    except (ImportError, OSError):  # not available on this platform
        return 0.0
