"""numba's on-disk cache (``cache=True``) knows a function's own file only: a cached function
that calls compiled code of another file keeps that code as it was when it was cached, after
the other file has changed (numba's documented limit, numba/numba#1833). ``track`` closes the
gap for a module: it stamps the module's cache with the contents of the files it calls into,
and empties the module's cache index when the stamp no longer matches, so the functions are
compiled afresh from the current sources.
"""
from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path


def track(namespace: dict, *dependencies) -> bool:
    """Call at the end of a module (``track(globals(), fast)``) whose cached njit functions
    call those of the modules ``dependencies``. Returns True when it emptied the caches
    (a dependency changed since they were written, or they were never stamped)."""
    from numba.core.caching import FunctionCache
    from numba.core.registry import CPUDispatcher

    module = namespace["__name__"]
    cached = [value for value in namespace.values()
              if isinstance(value, CPUDispatcher) and value.py_func.__module__ == module
              and isinstance(getattr(value, "_cache", None), FunctionCache)]
    if not cached:
        return False
    digest = hashlib.sha256()
    for dependency in dependencies:
        digest.update(Path(dependency.__file__).read_bytes())
    stamp = digest.hexdigest()
    path = Path(cached[0]._cache.cache_path) / f"{module}.dependencies"
    try:
        if path.read_text() == stamp:
            return False
    except OSError:
        pass
    for dispatcher in cached:
        dispatcher._cache.flush()
    # replace, not write: a process starting at the same time reads the old stamp or the new
    try:
        handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=path.name)
        with os.fdopen(handle, "w") as out:
            out.write(stamp)
        os.replace(temporary, path)
    except OSError:
        pass  # a read-only cache: numba then compiles in memory anyway
    return True


def uncached(functions) -> list:
    """Those of ``functions`` (njit dispatchers) whose first call in this process will compile
    them: numba's on-disk cache holds nothing for their current source (a fresh install, a
    changed file, or caches emptied by ``track``), or they are not cached at all.

    Cheap: it reads each function's small index file and compiles or loads nothing. It does not
    tell signatures apart: a function cached for other argument types counts as cached."""
    out = []
    for function in functions:
        cache = getattr(function, "_cache", None)
        index = getattr(cache, "_cache_file", None)
        if index is None:  # not cache=True (or numba's layout changed): nothing to look at
            out.append(function)
            continue
        try:
            cached = bool(index._load_index())
        except Exception:  # an unreadable index is rewritten by the compile it leads to
            cached = False
        if not cached:
            out.append(function)
    return out
