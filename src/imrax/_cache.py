"""Programs that are not traced twice: a disk cache of exported programs.

A jitted imrax program (a solve, a fit) costs seconds of Python tracing and XLA compilation
before it runs for a fraction of a second. With the cache on, the first process to run a
program exports it (`jax.export`: the traced, lowered StableHLO) to the user's cache
directory, and JAX's persistent compilation cache keeps the compiled executable beside it;
a later process deserialises the program instead of tracing it, and loads the executable
instead of compiling it.

```python
import imrax
imrax.cache.enable()          # once per process; the `imrax` command does this by default
```

Switch it off with the environment variable `IMRAX_NO_CACHE=1` (or `imrax.cache.disable()`,
or the CLI's `--no-cache`); `IMRAX_CACHE_DIR` moves it (default: platformdirs'
user cache directory, e.g. `~/.cache/imrax`).

**What makes an entry.** The key is a hash of everything static: the function, the static
part of its arguments (component types and their static fields, solver, grid size, saving
options: the same split into static and traced values as `equinox.filter_jit`), the shape,
dtype and weak type of every array, the float64 flag, the platform, the versions of imrax,
jax, jaxlib, diffrax, equinox, lineax, optimistix and optax, and a hash of imrax's own
source files (so an edited checkout never loads a program of the code before the edit).
A new value of a traced argument (a modulus, a tolerance, an end time) reuses the entry.

**What is never used.** An entry whose checksum, key or format does not match (a truncated
or corrupt file, another version) is ignored with one warning and rebuilt.

**Only concrete calls use it.** Inside `jax.jit`, `jax.grad` or `jax.vmap` the arguments are
tracers and the call goes through `equinox.filter_jit` as before (an exported program is a
forward program).

**Equinox's runtime checks.** `equinox.error_if` lowers to a host callback, which
`jax.export` cannot serialise. imrax's programs report failures through their typed results
(`imrax.RESULTS`, `throw=False` in every solver), and the checks inside diffrax only guard
arguments imrax has already validated; so the `imrax` command sets `EQX_ON_ERROR=nan` before
it imports equinox. A library user who wants exported programs sets the same variable before
importing imrax; without it `enable()` still switches on JAX's compilation cache (the compile
is saved, the tracing is not) and says so once.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import os
import pickle
import platform
import re
import sys
import threading
import time
import warnings
from pathlib import Path

import equinox as eqx
import jax
import jax.core  # explicit, for type checkers (jax imports it anyway)

ENV_DISABLE = "IMRAX_NO_CACHE"
ENV_DIR = "IMRAX_CACHE_DIR"

#: Bumped whenever the layout of an entry changes.
FORMAT = 1
_MAGIC = b"IMRAXEXP"

_lock = threading.Lock()
_state: dict = {"dir": None, "exported": False}
#: key -> compiled `Exported.call`: programs loaded or built in this process.
_memory: dict = {}
#: keys whose program cannot be exported (host callbacks, unpicklable statics).
_uncacheable: set = set()
_warned: set = set()
#: Counters for tests and benchmarks: entries built, loaded from disk, reused from memory.
stats = {"built": 0, "loaded": 0, "served": 0, "rejected": 0, "bypassed": 0}


def _warn_once(tag: str, message: str) -> None:
    if tag not in _warned:
        _warned.add(tag)
        warnings.warn(message, RuntimeWarning, stacklevel=3)


def default_dir() -> Path:
    """The cache directory: `$IMRAX_CACHE_DIR`, else the user cache directory of imrax."""
    env = os.environ.get(ENV_DIR)
    if env:
        return Path(env).expanduser()
    import platformdirs

    return Path(platformdirs.user_cache_dir("imrax"))


def disabled_by_environment() -> bool:
    """True when `IMRAX_NO_CACHE` is set to anything but '', '0', 'false' or 'no'."""
    return os.environ.get(ENV_DISABLE, "").strip().lower() not in ("", "0", "false", "no")


def _checks_are_callbacks() -> bool:
    return os.environ.get("EQX_ON_ERROR", "raise") not in ("nan", "off")


def enable(path=None, *, compilation_cache: bool = True) -> Path | None:
    """Switch the cache on for this process and return its directory (`None` when
    `IMRAX_NO_CACHE` is set, which wins over this call).

    - `path`: the directory; default [`imrax.cache.default_dir`][].
    - `compilation_cache`: also point JAX's persistent compilation cache at `path/xla`
      (compiled executables; reset so that it takes effect even after earlier compiles).
    """
    if disabled_by_environment():
        disable()
        return None
    root = Path(path).expanduser() if path is not None else default_dir()
    (root / "programs").mkdir(parents=True, exist_ok=True)
    if compilation_cache:
        from jax.experimental.compilation_cache import compilation_cache as cc

        (root / "xla").mkdir(parents=True, exist_ok=True)
        cc.set_cache_dir(str(root / "xla"))
        # Every executable, however small: a command's eager operations (argument
        # conversions, the result's flags) each cost ~40 ms to compile and ~1 ms to load.
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        cc.reset_cache()
    with _lock:
        _state["dir"] = root
        _state["exported"] = not _checks_are_callbacks()
    if _checks_are_callbacks():
        _warn_once(
            "callbacks",
            "imrax.cache: equinox's runtime checks are on "
            "(EQX_ON_ERROR is not 'nan'), so programs cannot be exported: only their "
            "compiled code is cached. Set EQX_ON_ERROR=nan before importing imrax to "
            "cache the traced programs too (the imrax command does).",
        )
    return root


def disable() -> None:
    """Switch the program cache off for this process (programs already loaded are dropped)."""
    with _lock:
        _state["dir"] = None
        _state["exported"] = False
        _memory.clear()


def directory() -> Path | None:
    """The active cache directory, or `None` when the cache is off."""
    return _state["dir"]


def clear(path=None) -> int:
    """Delete every exported program in the cache directory; returns how many."""
    root = Path(path) if path is not None else (_state["dir"] or default_dir())
    n = 0
    for f in (root / "programs").glob("*.bin"):
        f.unlink(missing_ok=True)
        n += 1
    _memory.clear()
    return n


@functools.lru_cache(maxsize=1)
def _source_hash() -> str:
    h = hashlib.sha256()
    pkg = Path(__file__).resolve().parent
    for f in sorted(pkg.rglob("*.py")):
        h.update(str(f.relative_to(pkg)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def _version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "absent"


@functools.cache
def _environment(x64: bool, backend: str) -> bytes:
    parts = [
        f"format={FORMAT}",
        f"python={sys.version_info[:2]}",
        f"machine={platform.machine()}",
        f"backend={backend}",
        f"x64={x64}",
        f"eqx_on_error={os.environ.get('EQX_ON_ERROR', 'raise')}",
        f"source={_source_hash()}",
    ]
    parts += [
        f"{n}={_version(n)}"
        for n in ("imrax", "jax", "jaxlib", "diffrax", "equinox", "lineax", "optimistix", "optax")
    ]
    return "\n".join(parts).encode()


def fingerprint() -> str:
    """The part of every key that is not the call: versions, platform, source, flags."""
    return hashlib.sha256(
        _environment(bool(jax.config.jax_enable_x64), jax.default_backend())  # pyright: ignore[reportAttributeAccessIssue] - a config flag, not in jax's stubs
    ).hexdigest()


def _split(args, kwargs):
    leaves, treedef = jax.tree_util.tree_flatten((args, kwargs))
    is_arr = tuple(eqx.is_array(x) for x in leaves)
    dyn = [x for x, a in zip(leaves, is_arr) if a]
    static = [None if a else x for x, a in zip(leaves, is_arr)]
    return dyn, (treedef, static, is_arr)


def _merge(dyn, layout):
    treedef, static, is_arr = layout
    it = iter(dyn)
    return jax.tree_util.tree_unflatten(
        treedef, [next(it) if a else s for s, a in zip(static, is_arr)]
    )


def _spec(x) -> jax.ShapeDtypeStruct:
    weak = bool(getattr(x, "weak_type", False))
    return jax.ShapeDtypeStruct(tuple(x.shape), x.dtype, weak_type=weak)


def _key(name: str, layout, specs) -> str | None:
    try:
        static_bytes = pickle.dumps(layout, protocol=4)
    except Exception:  # noqa: BLE001 - a static we cannot hash (a lambda): no cache
        return None
    h = hashlib.sha256()
    h.update(name.encode())
    h.update(static_bytes)
    h.update(repr([(s.shape, str(s.dtype), s.weak_type) for s in specs]).encode())
    h.update(fingerprint().encode())
    return h.hexdigest()


def _entry_path(key: str) -> Path:
    return _state["dir"] / "programs" / f"{key}.bin"


def _write(path: Path, key: str, blob: bytes | bytearray) -> None:
    payload = pickle.dumps({"key": key, "format": FORMAT, "exported": bytes(blob)}, protocol=4)
    digest = hashlib.sha256(payload).digest()
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_bytes(_MAGIC + digest + payload)
    os.replace(tmp, path)  # atomic: a reader sees the old entry or the new one, whole


def _read(path: Path, key: str):
    """The `jax.export.Exported` at `path`, `None` when there is none; raises
    `ValueError` naming the reason when the file is there but unusable."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        return None
    head = len(_MAGIC) + 32
    if len(raw) < head or raw[: len(_MAGIC)] != _MAGIC:
        raise ValueError("not an imrax cache entry (truncated or foreign)")
    payload = raw[head:]
    if hashlib.sha256(payload).digest() != raw[len(_MAGIC) : head]:
        raise ValueError("checksum mismatch (truncated or corrupt)")
    entry = pickle.loads(payload)
    if entry.get("format") != FORMAT or entry.get("key") != key:
        raise ValueError("written for another key or format")
    return jax.export.deserialize(bytearray(entry["exported"]))


def _build(fn, layout, specs):
    def flat(*dyn):
        args, kwargs = _merge(list(dyn), layout)
        return fn(*args, **kwargs)

    _exporting.depth += 1
    try:
        jitted = jax.jit(flat)
        try:
            return jax.export.export(jitted)(*specs)
        except ValueError as e:
            if "custom call" not in str(e):
                raise
        # Custom calls without a cross-version compatibility guarantee (LAPACK kernels on
        # older jaxlibs), which jax.export checks for: an entry is only ever loaded by the
        # same jax, jaxlib and platform (they are in its key), so that guarantee is not
        # needed here. (Tried first without: finding the targets costs a second lowering.)
        text = jitted.trace(*specs).lower().as_text()
        checks = [
            jax.export.DisabledSafetyCheck.custom_call(t)
            for t in sorted(set(re.findall(r"custom_call @([\w.$-]+)", text)))
        ]
        return jax.export.export(jitted, disabled_checks=checks)(*specs)
    finally:
        _exporting.depth -= 1


class _Exporting(threading.local):
    depth = 0


_exporting = _Exporting()


def exporting() -> bool:
    """True while a program is being traced for export: code that would add a host
    callback (an evaluation counter) leaves it out then."""
    return _exporting.depth > 0


def cached(fn=None, *, name: str | None = None):
    """Like `equinox.filter_jit`, and served from the program cache when it is on and every
    array argument is concrete. `fn` must return arrays in builtin containers (tuples,
    lists, dicts, None), which an exported program records itself.

    The wrapper has `prepare(*args, **kwargs)`: load or build and compile the program for
    these arguments ahead of the call; returns the seconds it took (0 when it was ready),
    or `None` when the call would not be served from the cache; and `key(*args, **kwargs)`,
    the entry's key."""
    if fn is None:
        return functools.partial(cached, name=name)
    jitted = eqx.filter_jit(fn)
    qual = name or f"{fn.__module__}.{fn.__qualname__}"

    def describe(args, kwargs):
        """(key, dynamic arguments, layout, specs); key None when not cacheable."""
        dyn, layout = _split(args, kwargs)
        if any(isinstance(x, jax.core.Tracer) for x in dyn):
            return None, dyn, layout, None
        specs = [_spec(x) for x in dyn]
        return _key(qual, layout, specs), dyn, layout, specs

    def lookup(args, kwargs):
        """(compiled program or None, dynamic arguments, seconds spent getting it)."""
        if _state["dir"] is None or not _state["exported"]:
            return None, None, 0.0
        key, dyn, layout, specs = describe(args, kwargs)
        if key is None or key in _uncacheable:
            stats["bypassed"] += 1
            return None, None, 0.0
        entry = _memory.get(key)
        if entry is not None:
            return entry, dyn, 0.0
        t = time.perf_counter()
        entry = _load_or_build(key, qual, fn, layout, specs)
        return entry, dyn, time.perf_counter() - t

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        entry, dyn, _ = lookup(args, kwargs)
        if entry is None:
            return jitted(*args, **kwargs)
        stats["served"] += 1
        assert dyn is not None  # lookup returns the arguments with every entry
        return entry(*dyn)

    def prepare(*args, **kwargs):
        entry, _, seconds = lookup(args, kwargs)
        return None if entry is None else seconds

    def key(*args, **kwargs):
        """The entry's key for these arguments (`None`: would not be cached)."""
        return describe(args, kwargs)[0]

    # (attributes on the wrapper function, which pyright does not model)
    wrapper.jitted = jitted  # pyright: ignore[reportAttributeAccessIssue]
    wrapper.prepare = prepare  # pyright: ignore[reportAttributeAccessIssue]
    wrapper.key = key  # pyright: ignore[reportAttributeAccessIssue]
    return wrapper


def forget() -> None:
    """Drop the programs held in memory (their compiled code is freed; the files stay).
    Call it with `jax.clear_caches()` in long sessions (see the README)."""
    _memory.clear()


def _load_or_build(key, qual, fn, layout, specs):
    path = _entry_path(key)
    try:
        got = _read(path, key)
    except Exception as e:  # noqa: BLE001 - any unreadable entry is rebuilt, never used
        stats["rejected"] += 1
        _warn_once(f"bad:{path}", f"imrax.cache: ignoring {path.name} ({e}); rebuilding it.")
        got = None
    if got is not None:
        exported = got
        stats["loaded"] += 1
    else:
        try:
            try:
                exported = _build(fn, layout, specs)
            except NotImplementedError:
                # An inner jitted function traced earlier in this process with its host
                # callbacks (a fit run with `progress`, whose evaluation counters are
                # callbacks outside an export) is reused from JAX's trace cache: trace
                # afresh once (this drops the process's compiled code, not the files)
                jax.clear_caches()
                exported = _build(fn, layout, specs)
        except NotImplementedError as e:  # host callbacks (equinox checks) or similar
            _uncacheable.add(key)
            _warn_once(
                "export",
                f"imrax.cache: {qual} cannot be exported ({e}); it is "
                "traced as usual. Set EQX_ON_ERROR=nan before importing imrax.",
            )
            return None
        stats["built"] += 1
        blob = exported.serialize()
        # Run what a later process will load, not the in-memory original (a deserialised
        # program's outputs are not weakly typed, the original's can be: the same types in
        # every process keep downstream keys equal).
        exported = jax.export.deserialize(blob)
        try:
            _write(path, key, blob)
        except Exception as e:  # noqa: BLE001 - cannot persist: still use it in memory
            _warn_once(f"write:{qual}", f"imrax.cache: could not write {path.name} ({e}).")
    # Compiled once here (JAX's persistent compilation cache serves the executable when a
    # previous process compiled it) and kept: `jax.clear_caches()` does not free it.
    entry = jax.jit(exported.call).lower(*specs).compile()
    _memory[key] = entry
    return entry
