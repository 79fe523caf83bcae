"""JAX's persistent compilation cache, in the user's cache directory.

A compiled program is written to disk and read back by the next process that compiles the same
program (same jaxpr, shapes, dtypes, flags, JAX and XLA versions), so a second run of a command
skips XLA compilation; tracing and lowering still run. Entry points that compile (the CLI verbs;
later the runtime and sweeps) call :func:`enable` once, before their first JAX computation.

Where: ``$WDOPT_CACHE_DIR/jax`` if ``WDOPT_CACHE_DIR`` is set, else
``$XDG_CACHE_HOME/wdopt/jax``, else ``~/.cache/wdopt/jax``. Delete the folder to clear it; it is not
size-bounded (JAX evicts only with the optional ``filelock`` package).

Two processes may share the folder. JAX itself writes an entry in place (``Path.write_bytes`` after
an ``exists()`` check, with no lock unless a size bound and ``filelock`` are set), so another
process can read a half-written entry (JAX warns and compiles instead) and two writers of one key
can interleave into a corrupt entry that is never rewritten. :func:`enable` therefore installs a
cache that writes each entry to a temporary file in the same folder and renames it into place
(``os.replace``, atomic on one filesystem): a reader sees no entry or a whole one, and of two
writers the last rename wins with a complete entry.

The cache is trusted code: anyone who can write to the folder can make JAX run what they wrote, so
the folder is created readable by its owner only.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

ENV_VAR = "WDOPT_CACHE_DIR"

# Cache every program, however small: reading an entry back (a few ms) beats even the smallest
# XLA:CPU compile (10-40 ms for one eager op), and the CLI's eager ops are most of its programs.
_MIN_COMPILE_TIME_S = 0.0
_MIN_ENTRY_SIZE_BYTES = -1  # -1: no size threshold, and JAX does not override it

_CACHE_SUFFIX = "-cache"  # JAX's entry file name is <key>-cache (jax._src.lru_cache)


def cache_root() -> Path:
    """Return wdopt's folder in the user's cache: ``$WDOPT_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/wdopt``, else ``~/.cache/wdopt`` (JAX's programs, the segmenter weights)."""
    root = os.environ.get(ENV_VAR)
    if not root:
        xdg = os.environ.get("XDG_CACHE_HOME")
        base = Path(xdg) if xdg else Path.home() / ".cache"
        root = str(base / "wdopt")
    return Path(root).expanduser()


def cache_dir() -> Path:
    """Return the folder of JAX's compiled programs (created by :func:`enable`, not here)."""
    return cache_root() / "jax"


def enable(path: str | Path | None = None) -> Path:
    """Turn on JAX's persistent compilation cache in ``path`` (default :func:`cache_dir`).

    Call it before the first JAX computation of the process. Calling it again is harmless; the
    first folder a process used stays in use (JAX opens its cache once per process).

    Returns:
        The folder in use.
    """
    import jax
    from jax._src import compilation_cache as jax_cc

    folder = Path(path) if path is not None else cache_dir()
    current = jax_cc._cache
    if current is not None:  # already open (an earlier call, or the user's own set-up)
        return Path(str(current._path))
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", _MIN_COMPILE_TIME_S)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", _MIN_ENTRY_SIZE_BYTES)
    with jax_cc._cache_initialized_mutex:
        if jax_cc._cache is None:
            jax_cc._cache = _atomic_cache(folder)
            jax_cc._cache_initialized = True
    return folder


def _atomic_cache(folder: Path) -> Any:
    """Return JAX's file cache over ``folder`` with atomic writes (see the module docstring)."""
    from jax._src.lru_cache import LRUCache

    class AtomicFileCache(LRUCache):
        def put(self, key: str, value: bytes) -> None:
            if not key:
                raise ValueError("key cannot be empty")
            final = Path(str(self.path)) / f"{key}{_CACHE_SUFFIX}"
            if final.exists():
                return
            fd, tmp = tempfile.mkstemp(dir=final.parent, prefix=f".{key}.", suffix=".tmp")
            try:
                with os.fdopen(fd, "wb") as fh:
                    fh.write(value)
                os.replace(tmp, final)
            except BaseException:
                Path(tmp).unlink(missing_ok=True)
                raise

    return AtomicFileCache(str(folder), max_size=-1)
