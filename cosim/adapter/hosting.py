"""Living in the host's process: the pythonfmu/pythonfmu3 and glibc work-arounds both slaves share.

pythonfmu 0.7 and pythonfmu3 0.3.4 start (or join) the host's Python, put the FMU's resources
folder first on ``sys.path``, and keep a global ``PyState`` that glibc's exit order double-frees
(docs/architecture.md, "Known pythonfmu defects worked around"). The functions here are the
one home of those work-arounds: the resources folder moved to the end of ``sys.path`` and taken
off where the host is robocosim itself (:func:`is_whole_package`), the ``PyState`` emptied
early or first at exit, and the signal a contained ``KeyboardInterrupt`` re-raises for the host.
"""
from __future__ import annotations

import _thread
import ctypes
import os
import signal
import sys
from typing import Any

__all__ = ["SIGINT", "incref", "decref", "demote_resources_path", "forget_resources_path", "drop_duplicate_path",
           "release_pythonfmu_state", "finalize_pythonfmu_library", "python_started_by_pythonfmu", "is_whole_package", "WHOLE_PACKAGE_MARKER"]

#: A file that only the whole ``cosim`` package has, never an FMU's adapter-only copy: the
#: command line, at the top of the package (it cannot move below a layer).
WHOLE_PACKAGE_MARKER = "cli.py"


def is_whole_package() -> bool:
    """Whether this process's ``cosim`` is the whole robocosim package, not an FMU's adapter copy."""
    folders = getattr(sys.modules.get("cosim"), "__path__", None) or []
    return any(os.path.isfile(os.path.join(folder, WHOLE_PACKAGE_MARKER)) for folder in folders)


class Signal(int):
    """A signal number whose attribute ``raise_again`` re-raises that signal for the host.

    Reading the attribute calls ``_thread.interrupt_main(signum)`` directly from C (a
    property whose getter is a builtin), so no Python bytecode runs between raising the
    signal and the entry point's ``return``: CPython only looks at pending signals when
    bytecode runs, so the host's signal handler (by default: ``KeyboardInterrupt``) runs in
    the host's own code right after the FMI call returns, never inside this adapter.
    """

    __slots__ = ()
    raise_again = property(_thread.interrupt_main)


SIGINT = Signal(signal.SIGINT)

incref = ctypes.pythonapi.Py_IncRef
incref.argtypes = [ctypes.py_object]
incref.restype = None
decref = ctypes.pythonapi.Py_DecRef
decref.argtypes = [ctypes.py_object]
decref.restype = None


def loaded_library(resources: str, identifier: str, platform: str = "linux64") -> ctypes.CDLL | None:
    """The FMU's own shared library (Linux; ``platform`` is the FMI 2.0 folder name,
    ``x86_64-linux`` in FMI 3.0), if it is loaded; a new reference to it."""
    from pathlib import Path

    library = Path(resources).parent / "binaries" / platform / f"{identifier}.so"
    try:
        return ctypes.CDLL(str(library), mode=os.RTLD_NOLOAD | os.RTLD_NOW)
    except OSError:
        return None


def resources_entries(resources: str | None) -> list[str]:
    """The ``sys.path`` entries that are this FMU's resources folder."""
    if not resources:
        return []
    target = os.path.realpath(resources)
    return [p for p in sys.path if p and os.path.realpath(p) == target]


def demote_resources_path(resources: str | None) -> None:
    """Move this FMU's resources folder from the front of ``sys.path`` to its end.

    pythonfmu (and pythonfmu3) put it first, so that the FMU's script and packages import.
    Once they have, first place is harmful: the folder holds a partial copy of ``cosim``
    (the adapter only), and every process this one starts with ``multiprocessing``'s spawn
    (Dask's workers among them) inherits ``sys.path`` and would import that copy instead of
    the installed robocosim ("No module named 'cosim.study.parallel'": the workers died at once).
    At the end it still serves the FMU's own later imports where nothing else provides them.
    (Moved, not removed, here: pythonfmu's builder constructs the slave too, between putting
    the folder on ``sys.path`` and removing it again; see :func:`forget_resources_path`.)
    """
    entries = resources_entries(resources)
    for entry in entries:
        sys.path.remove(entry)
    if entries:
        sys.path.append(entries[0])


def forget_resources_path(resources: str | None) -> None:
    """Take this FMU's resources folder off ``sys.path`` where the host runs robocosim itself.

    Called when the host starts using the instance (FMI 2.0 ``setupExperiment``, FMI 3.0
    ``enterInitializationMode``). In a process whose ``cosim`` is the whole package, not an
    FMU's adapter-only copy (robocosim's own master, a script that imported robocosim), the
    host provides ``cosim``, ``plant_models`` and ``controller_models``, and the folder, even
    at the end of ``sys.path``, would still shadow a robocosim that only an import hook finds
    (an editable install) for every process spawned later. Elsewhere (a tool that knows nothing of
    robocosim) it stays at the end, where :func:`demote_resources_path` put it.
    """
    entries = resources_entries(resources)
    if not entries:
        return
    # the whole package, not the adapter-only copy of this FMU or of another one loaded first
    if is_whole_package():
        for entry in entries:
            sys.path.remove(entry)


def python_started_by_pythonfmu() -> bool:
    """Whether this interpreter was started by pythonfmu's library for a non-Python host.

    pythonfmu 0.7's ``PyState`` calls ``Py_Initialize()`` itself when the host has not
    started Python (a C or C++ host such as the ecos command-line tool); its destructor then
    ends with ``Py_Finalize``, so destroying it while a slave is being built finalizes the
    running interpreter under us (the host's main thread exits inside the FMU and the process
    hangs as a zombie). Such an interpreter has no command line: ``sys.orig_argv`` is empty,
    where a Python process (``python``, ``python -c``, the REPL, a Jupyter kernel) has at
    least the interpreter's own name in it.
    """
    return not getattr(sys, "orig_argv", None)


EXIT_HANDLERS: dict[str, Any] = {}  # FMI entry point -> the pinned library registered (once per process)


def first_pythonfmu_library(entry_point: str = "fmi2Instantiate") -> ctypes.CDLL | None:
    """The first library of a pythonfmu family the process loaded (the one glibc pins).

    ``dl_iterate_phdr`` lists the loaded objects in load order; the first that exports
    ``finalizePythonInterpreter`` and ``entry_point`` (``fmi2Instantiate``: pythonfmu 0.7;
    ``fmi3InstantiateCoSimulation``: pythonfmu3, whose library has the same design) is the
    one whose ``STB_GNU_UNIQUE`` symbols the others of its family bind to, so it is never
    unmapped.
    """
    class _Info(ctypes.Structure):
        _fields_ = [("address", ctypes.c_void_p), ("name", ctypes.c_char_p)]

    names: list[bytes] = []
    visit = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(_Info), ctypes.c_size_t, ctypes.c_void_p)(
        lambda info, size, data: names.append(info.contents.name or b"") or 0)
    ctypes.CDLL(None).dl_iterate_phdr(visit, None)
    for name in names:
        if not name.endswith(b".so"):
            continue
        try:
            library = ctypes.CDLL(name.decode(errors="replace"), mode=os.RTLD_NOLOAD | os.RTLD_NOW)
        except OSError:
            continue
        if hasattr(library, "finalizePythonInterpreter") and hasattr(library, entry_point):
            return library
    return None


def finalize_python_first_at_exit(entry_point: str = "fmi2Instantiate") -> None:
    """In a non-Python host, empty the pinned library's ``PyState`` first thing at ``exit()``.

    There the same exit-time use after free happens (docs/architecture.md, pythonfmu defect
    3), and the ``PyState`` cannot be destroyed early because it owns the interpreter. glibc
    runs ``atexit``/``__cxa_atexit`` handlers in reverse order of registration, so a handler
    registered now (after the library's static destructor was registered, at its load)
    runs before it: it calls ``finalizePythonInterpreter``, which destroys the ``PyState``
    (``Py_Finalize``, as the static destructor would have, from the exiting thread) and
    empties the pointer, so that neither destructor touches freed memory afterwards. The
    function is the pinned library's own C function, registered directly (no Python
    callback runs at exit); the library is never unmapped, so its address stays valid.
    """
    if entry_point in EXIT_HANDLERS:
        return
    library = first_pythonfmu_library(entry_point)
    if library is None:
        return
    libc = ctypes.CDLL(None)
    libc.__cxa_atexit.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    libc.__cxa_atexit.restype = ctypes.c_int
    if libc.__cxa_atexit(ctypes.cast(library.finalizePythonInterpreter, ctypes.c_void_p), None, None) == 0:
        EXIT_HANDLERS[entry_point] = library


def release_pythonfmu_state(resources: str | None, identifier: str, platform: str = "linux64",
                             entry_point: str = "fmi2Instantiate") -> None:
    """Empty pythonfmu 0.7's per-library ``PyState`` pointer now, so that exit cannot crash.

    pythonfmu 0.7's library keeps a global ``std::shared_ptr<PyState>``, released by two
    destructors: its C++ static destructor and an ELF destructor that calls the exported
    ``finalizePythonInterpreter``. glibc pins the first such library a process loads (its
    ``STB_GNU_UNIQUE`` symbols), so those run at ``exit()``, static destructor first, and
    the second then writes into the freed block: now and then glibc aborts with "corrupted
    double-linked list" after the host's work is done (docs/architecture.md). The object is
    idle in a Python host and no instance holds it, so this instance, while the wrapper
    constructs it, calls ``finalizePythonInterpreter`` of the library it runs in: both
    destructors then find nothing. Only on Linux (the defect is glibc's exit order), only
    for the library already loaded from this FMU (``RTLD_NOLOAD``), so a build, which
    instantiates the class without any library, does nothing, and never when the
    ``PyState`` started this interpreter (a non-Python host, :func:`python_started_by_pythonfmu`):
    there its destructor is ``Py_Finalize``, which must wait for the host's exit.
    """
    if not resources or not sys.platform.startswith("linux"):
        return
    if python_started_by_pythonfmu():
        finalize_python_first_at_exit(entry_point)  # the PyState owns this interpreter: not now, but first at exit
        return
    handle = loaded_library(resources, identifier, platform)
    if handle is None:  # not running in an FMU (a build), or another layout
        return
    finalize_pythonfmu_library(handle)
    import _ctypes

    _ctypes.dlclose(handle._handle)  # give back the reference RTLD_NOLOAD took


def finalize_pythonfmu_library(library: Any) -> None:
    """Empty the ``PyState`` pointer of one loaded pythonfmu 0.7 (or pythonfmu3) library now.

    Calls the library's exported ``finalizePythonInterpreter``, so that neither of its two
    exit-time destructors finds anything to release (:func:`release_pythonfmu_state` says
    why). Inside our FMUs the slave does it for the library it runs in; the engine does it
    too right after instantiating any pythonfmu FMU (one built elsewhere included); a second
    call finds the pointer empty. Does nothing for a library without that function.
    """
    try:
        finalize = library.finalizePythonInterpreter
    except AttributeError:  # not pythonfmu's wrapper
        return
    finalize.argtypes = []
    finalize.restype = None
    finalize()


def drop_duplicate_path(resources: str | None) -> None:
    """Keep one entry of ``resources`` in ``sys.path`` (pythonfmu3 adds one per instance)."""
    while resources and sys.path.count(resources) > 1:
        del sys.path[len(sys.path) - 1 - sys.path[::-1].index(resources)]
