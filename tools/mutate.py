"""Mutation testing of robocosim: apply small deliberate mistakes, one at a time, and run the tests.

Each mutation of ``tools/mutations.toml`` is one plausible mistake (an operator, a constant,
an off-by-one, a dropped term, a swapped argument) written as an exact snippet of the
source and its replacement, with the tests that should notice it. For every mutation this
tool makes a fresh copy of the tree, applies the mutation there, and runs the mutation's
pytest selection in the copy; the mutation is *killed* when the selection fails and
*survives* when it passes -- a survivor marks a place where the suite is blind. Run it
from a checkout, with the interpreter of your development environment::

    python tools/mutate.py                 # a full pass: table of every mutation, exit 0 iff all killed
    python tools/mutate.py --list          # the list, one line each
    python tools/mutate.py --check         # every snippet found exactly once (no tests run)
    python tools/mutate.py --only metrics-overshoot-normalisation --only ct-damping-sign
    python tools/mutate.py --show ct-damping-sign  # the mutation as a diff
    python tools/mutate.py --jobs 2 --timeout 900

What a run of a copy sees (so that the tests exercise the mutated sources, and only them):

* the copy's packages first on ``PYTHONPATH`` (an editable install of this or another
  checkout comes later on ``sys.path``: setuptools appends its finder to ``sys.meta_path``),
  checked before the pass by importing ``cosim``, ``plant_models``, ``controller_models`` and
  ``robocosim`` in the copy's environment (the pass stops if any comes from elsewhere);
* ``ROBOCOSIM_FMU_DIR``, ``XDG_CACHE_HOME`` and ``TMPDIR`` inside the copy's own folder:
  FMUs are built from the mutated sources, and parallel copies share nothing;
* the working directory is the copy, and the copy is removed afterwards.

Before the mutations, a *baseline* runs every selection on an unmutated copy: a selection
that fails there, or selects no test, would "kill" its mutations for nothing, so the pass
stops (``--no-baseline`` skips it, e.g. for a quick ``--only``).

A mutation whose snippet is not found exactly once in its file is an error of the list (the
code changed under it): the pass reports it and exits non-zero, so the list cannot rot
silently. ``tests/tools/test_mutate_tool.py`` checks this in CI.

Exit status: 0 if every mutation run was killed; 1 if one survived or could not be judged;
2 for an error of the list or of the environment.
"""
from __future__ import annotations

import argparse
import concurrent.futures
import difflib
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIST = Path(__file__).resolve().with_name("mutations.toml")
PACKAGES = ("cosim", "plant_models", "controller_models", "robocosim")
PYTEST_OPTIONS = ("-x", "-q", "-p", "no:cacheprovider", "-rfE", "--no-header")
DEFAULT_TIMEOUT = 900.0
_ID = re.compile(r"^[a-z0-9][a-z0-9-]*$")
_KEYS = {"id", "file", "original", "replacement", "description", "tests", "named"}


class ListError(Exception):
    """A mutation of the list cannot be applied as written (one line)."""


class EnvironmentProblem(Exception):
    """The copy's environment would not run the copy's sources (one line)."""


@dataclass(frozen=True)
class Mutation:
    """One deliberate mistake: ``original`` (exactly once in ``file``) becomes ``replacement``.

    ``tests`` are pytest arguments (node ids, files, ``-k``/``-m`` expressions) that must
    fail on the mutated tree; ``named`` marks a mistake that issue 14 names explicitly.
    """

    id: str
    file: str
    original: str
    replacement: str
    description: str
    tests: tuple[str, ...]
    named: bool = False

    def apply(self, tree: Path) -> None:
        """Apply the mutation to the copy at ``tree``; ListError unless the snippet is there once."""
        path = tree / self.file
        text = self.check(tree)
        path.write_text(text.replace(self.original, self.replacement, 1), encoding="utf-8")

    def check(self, tree: Path) -> str:
        """The text of ``file`` in ``tree``; ListError unless ``original`` occurs in it exactly once."""
        path = tree / self.file
        if not path.is_file():
            raise ListError(f"{self.id}: {self.file} does not exist")
        text = path.read_text(encoding="utf-8")
        count = text.count(self.original)
        if count != 1:
            raise ListError(f"{self.id}: the snippet occurs {count} times in {self.file}, not once: "
                            f"{_one_line(self.original)!r}")
        return text

    def diff(self, tree: Path) -> str:
        """The mutation as a unified diff against ``tree``."""
        text = self.check(tree)
        mutated = text.replace(self.original, self.replacement, 1)
        return "".join(difflib.unified_diff(text.splitlines(True), mutated.splitlines(True),
                                            f"a/{self.file}", f"b/{self.file}", n=1))


def _one_line(text: str, width: int = 70) -> str:
    flat = " ".join(text.split())
    return flat if len(flat) <= width else flat[: width - 3] + "..."


def load_mutations(path: Path = LIST) -> list[Mutation]:
    """The mutations of the list at ``path``, validated (ListError with one line if not)."""
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise ListError(f"{path}: {error}") from None
    entries = data.get("mutation")
    if not isinstance(entries, list) or not entries or set(data) != {"mutation"}:
        raise ListError(f"{path}: expected only [[mutation]] tables")
    mutations: list[Mutation] = []
    seen: set[str] = set()
    for k, entry in enumerate(entries):
        where = f"{path.name}: mutation {k + 1} ({entry.get('id', '?')})"
        unknown = set(entry) - _KEYS
        missing = _KEYS - {"named"} - set(entry)
        if unknown or missing:
            raise ListError(f"{where}: " + "; ".join(
                ([f"unknown keys {sorted(unknown)}"] if unknown else [])
                + ([f"missing keys {sorted(missing)}"] if missing else [])))
        if not all(isinstance(entry[key], str) for key in _KEYS - {"named"} if key in entry):
            raise ListError(f"{where}: every value but 'named' must be a string")
        if not _ID.match(entry["id"]) or entry["id"] in seen:
            raise ListError(f"{where}: id must be unique, lower case, digits and '-'")
        seen.add(entry["id"])
        if entry["original"] == entry["replacement"] or not entry["original"]:
            raise ListError(f"{where}: the replacement must differ from a non-empty original")
        if "\n" in entry["description"] or not entry["description"].strip():
            raise ListError(f"{where}: the description is one line")
        tests = tuple(shlex.split(entry["tests"]))
        if not tests:
            raise ListError(f"{where}: no tests")
        mutations.append(Mutation(id=entry["id"], file=entry["file"], original=entry["original"],
                                  replacement=entry["replacement"], description=entry["description"].strip(),
                                  tests=tests, named=bool(entry.get("named", False))))
    return mutations


# -- copies of the tree and their environment ---------------------------------------------------

def tree_files(root: Path) -> list[str]:
    """The files of the working tree (tracked, and new ones not ignored), relative paths."""
    try:
        listed = subprocess.run(["git", "-C", str(root), "ls-files", "-z", "--cached", "--others",
                                 "--exclude-standard"], capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        raise EnvironmentProblem(f"{root} is not a git checkout (the tree to copy is what git lists)") from None
    return sorted(name for name in listed.decode().split("\0") if name and (root / name).is_file())


def make_copy(root: Path, folder: Path, files: list[str]) -> Path:
    """A copy of the tree ``root`` (its ``files``) in ``folder / "tree"``; returns that path."""
    tree = folder / "tree"
    for name in files:
        target = tree / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / name, target)
    (tree / "fmus").mkdir(exist_ok=True)
    return tree


def copy_environment(folder: Path) -> dict[str, str]:
    """Environment variables under which the copy in ``folder`` runs only its own sources."""
    tree = folder / "tree"
    for name in ("cache", "tmp"):
        (folder / name).mkdir(exist_ok=True)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTEST_", "COV_"))}
    env.update(PYTHONPATH=str(tree), ROBOCOSIM_FMU_DIR=str(tree / "fmus"), XDG_CACHE_HOME=str(folder / "cache"),
               TMPDIR=str(folder / "tmp"), MPLBACKEND="Agg", PYTHONHASHSEED="0")
    return env


def check_environment(python: str, folder: Path) -> None:
    """EnvironmentProblem unless the copy's packages are the ones its interpreter imports."""
    tree = (folder / "tree").resolve()
    probe = ("import importlib, pathlib\n"
             f"for name in {PACKAGES!r}:\n"
             "    print(name, pathlib.Path(importlib.import_module(name).__file__).resolve())\n")
    done = subprocess.run([python, "-c", probe], cwd=folder, env=copy_environment(folder),
                          capture_output=True, text=True, timeout=120)
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["?"])[-1]
        raise EnvironmentProblem(f"the unmutated copy cannot import robocosim's packages: {last}")
    for line in done.stdout.splitlines():
        name, _, where = line.partition(" ")
        if not Path(where).is_relative_to(tree):
            raise EnvironmentProblem(f"in the copy's environment {name} is imported from {where}, not from the "
                                     f"copy {tree}; run with an interpreter where nothing shadows PYTHONPATH")


# -- running a selection ----------------------------------------------------------------------

@dataclass
class Outcome:
    """What one pytest run of a selection did."""

    status: str  # "killed" | "survived" | "timeout" | "error"
    first_failure: str
    seconds: float
    output: str = ""


#: pytest processes running now (each the leader of its own process group), for Ctrl-C
_RUNNING: set[subprocess.Popen] = set()
_RUNNING_LOCK = threading.Lock()


def stop_running() -> None:
    """Kill every pytest this process started that is still running, with what it started."""
    with _RUNNING_LOCK:
        for process in list(_RUNNING):
            try:
                os.killpg(process.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


_FAILURE = re.compile(r"^(?:FAILED|ERROR) (.+?)(?: - .*)?$", re.MULTILINE)


def run_pytest(python: str, folder: Path, arguments: tuple[str, ...], timeout: float,
               options: tuple[str, ...] = PYTEST_OPTIONS) -> Outcome:
    """Run pytest with ``arguments`` in the copy in ``folder``; a failure is ``killed``."""
    started = time.perf_counter()
    process = subprocess.Popen([python, "-m", "pytest", *options, *arguments], cwd=folder / "tree",
                               env=copy_environment(folder), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               text=True, start_new_session=True)
    with _RUNNING_LOCK:
        _RUNNING.add(process)
    try:
        output, _ = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)  # pytest and whatever it started (CLI runs, workers)
        output, _ = process.communicate()
        return Outcome("timeout", f"(no result after {timeout:g} s)", time.perf_counter() - started, output)
    finally:
        with _RUNNING_LOCK:
            _RUNNING.discard(process)
    seconds = time.perf_counter() - started
    if process.returncode == 0:
        return Outcome("survived", "", seconds, output)
    if process.returncode == 5:  # pytest: no tests collected -- the selection, not the mutation
        return Outcome("error", "(no tests collected)", seconds, output)
    failed = _FAILURE.search(output)
    if failed:
        first = failed.group(1)
    else:
        lines = [line for line in output.splitlines() if line.strip()]
        first = f"(pytest exit {process.returncode}: {_one_line(lines[-1]) if lines else 'no output'})"
    return Outcome("killed", first, seconds, output)


def run_mutation(mutation: Mutation, root: Path, files: list[str], python: str, timeout: float,
                 keep: Path | None = None) -> Outcome:
    """Copy the tree, apply ``mutation`` there, run its tests; the copy is removed (or moved
    to ``keep``)."""
    folder = Path(tempfile.mkdtemp(prefix=f"robocosim-mutate-{mutation.id}-"))
    try:
        tree = make_copy(root, folder, files)
        mutation.apply(tree)
        return run_pytest(python, folder, mutation.tests, timeout)
    finally:
        if keep is not None:
            keep.mkdir(parents=True, exist_ok=True)
            shutil.move(str(folder), str(keep / mutation.id))
        else:
            shutil.rmtree(folder, ignore_errors=True)


def _is_selection_of_ids(arguments: tuple[str, ...]) -> bool:
    return not any(a.startswith("-") for a in arguments)


def baseline(mutations: list[Mutation], root: Path, files: list[str], python: str, timeout: float) -> Outcome:
    """Run every selection of ``mutations`` on an unmutated copy (their union, once).

    Selections with options (``-k``, ``-m``) are expanded to node ids first; one that selects
    nothing is a ListError. Returns the outcome of the union run ("survived" = all passed).
    """
    folder = Path(tempfile.mkdtemp(prefix="robocosim-mutate-baseline-"))
    try:
        make_copy(root, folder, files)
        check_environment(python, folder)
        union: dict[str, None] = {}
        for arguments in dict.fromkeys(m.tests for m in mutations):
            if _is_selection_of_ids(arguments):
                union.update(dict.fromkeys(arguments))
                continue
            collected = run_pytest(python, folder, arguments, timeout,
                                   ("--collect-only", "-q", "-p", "no:cacheprovider", "--no-header"))
            ids = [line for line in collected.output.splitlines() if "::" in line and not line.startswith(" ")]
            if collected.status == "error" or not ids:
                users = ", ".join(m.id for m in mutations if m.tests == arguments)
                raise ListError(f"{users}: the selection {shlex.join(arguments)!r} selects no test")
            union.update(dict.fromkeys(ids))
        whole_files = {a for a in union if "::" not in a}
        selection = tuple(a for a in union if "::" not in a or a.split("::", 1)[0] not in whole_files)
        return run_pytest(python, folder, selection, timeout * 4, ("-q", "-p", "no:cacheprovider", "-rfE", "--no-header"))
    finally:
        shutil.rmtree(folder, ignore_errors=True)


# -- the command line ---------------------------------------------------------------------------

def _table(rows: list[tuple[Mutation, Outcome]]) -> str:
    width = max([len(m.id) for m, _ in rows] + [2])
    lines = [f"{'id':<{width}}  {'result':<8}  {'s':>5}  description / first failing test"]
    for mutation, outcome in rows:
        mark = "*" if mutation.named else " "
        lines.append(f"{mutation.id:<{width}}  {outcome.status:<8}  {outcome.seconds:5.0f} {mark}{mutation.description}")
        if outcome.first_failure:
            lines.append(f"{'':<{width}}  {'':<8}  {'':>5}   -> {outcome.first_failure}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n", 1)[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--list", action="store_true", help="print the mutations, one line each, and exit")
    parser.add_argument("--check", action="store_true",
                        help="check that every snippet occurs exactly once in the tree, run nothing")
    parser.add_argument("--show", metavar="ID", action="append", default=[], help="print a mutation as a diff")
    parser.add_argument("--only", metavar="ID", action="append", default=[],
                        help="run only this mutation (repeatable)")
    parser.add_argument("--jobs", type=int, default=1, help="mutations run in parallel (default 1)")
    parser.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT,
                        help=f"seconds per mutation before it counts as a timeout (default {DEFAULT_TIMEOUT:g})")
    parser.add_argument("--no-baseline", action="store_true",
                        help="skip running the selections on the unmutated tree first")
    parser.add_argument("--keep", type=Path, metavar="DIR",
                        help="keep each mutated copy (with its output) in DIR/<id> for inspection")
    parser.add_argument("--list-file", type=Path, default=LIST, help=argparse.SUPPRESS)
    parser.add_argument("--root", type=Path, default=ROOT, help=argparse.SUPPRESS)
    parser.add_argument("--python", default=sys.executable, help="interpreter that runs the copies' tests")
    args = parser.parse_args(argv)
    root = args.root.resolve()
    try:
        mutations = load_mutations(args.list_file)
    except ListError as error:
        print(f"mutate: error: {error}", file=sys.stderr)
        return 2
    by_id = {m.id: m for m in mutations}
    unknown = [i for i in args.only + args.show if i not in by_id]
    if unknown:
        print(f"mutate: error: no mutation {unknown[0]!r} (see --list)", file=sys.stderr)
        return 2
    if args.list:
        width = max(len(m.id) for m in mutations)
        for m in mutations:
            print(f"{m.id:<{width}} {'*' if m.named else ' '} {m.file}: {m.description}")
        print(f"{len(mutations)} mutations (* named by issue 14)")
        return 0
    problems = []
    for m in mutations:
        try:
            m.check(root)
        except ListError as error:
            problems.append(str(error))
    if problems:
        for problem in problems:
            print(f"mutate: error: {problem}", file=sys.stderr)
        return 2
    if args.show:
        for i in args.show:
            print(by_id[i].diff(root), end="")
        return 0
    if args.check:
        print(f"{len(mutations)} mutations, every snippet found exactly once in {root}")
        return 0
    selected = [by_id[i] for i in dict.fromkeys(args.only)] if args.only else mutations
    try:
        files = tree_files(root)
        started = time.perf_counter()
        if not args.no_baseline:
            print(f"baseline: the selections of {len(selected)} mutations on the unmutated tree ...",
                  file=sys.stderr, flush=True)
            base = baseline(selected, root, files, args.python, args.timeout)
            if base.status != "survived":
                print(base.output[-4000:], file=sys.stderr)
                print(f"mutate: error: the unmutated tree fails the selections ({base.status}: "
                      f"{base.first_failure}); fix that first", file=sys.stderr)
                return 2
            print(f"baseline passed in {base.seconds:.0f} s", file=sys.stderr, flush=True)
        else:
            folder = Path(tempfile.mkdtemp(prefix="robocosim-mutate-env-"))
            try:
                make_copy(root, folder, files)
                check_environment(args.python, folder)
            finally:
                shutil.rmtree(folder, ignore_errors=True)
    except (ListError, EnvironmentProblem) as error:
        print(f"mutate: error: {error}", file=sys.stderr)
        return 2
    rows: dict[str, tuple[Mutation, Outcome]] = {}
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=max(1, args.jobs))
    try:
        futures = {pool.submit(run_mutation, m, root, files, args.python, args.timeout, args.keep): m
                   for m in selected}
        for future in concurrent.futures.as_completed(futures):
            mutation = futures[future]
            try:
                outcome = future.result()
            except ListError as error:
                outcome = Outcome("error", str(error), 0.0)
            rows[mutation.id] = (mutation, outcome)
            print(f"[{len(rows)}/{len(selected)}] {mutation.id}: {outcome.status} ({outcome.seconds:.0f} s)"
                  + (f" {outcome.first_failure}" if outcome.first_failure else ""), file=sys.stderr, flush=True)
            if args.keep is not None:
                (args.keep / mutation.id / "pytest.txt").write_text(outcome.output)
    except KeyboardInterrupt:
        pool.shutdown(wait=False, cancel_futures=True)
        stop_running()
        print(f"mutate: interrupted after {len(rows)} of {len(selected)} mutations", file=sys.stderr)
        return 130
    pool.shutdown()
    ordered = [rows[m.id] for m in selected]
    print(_table(ordered))
    counts = {status: sum(1 for _, o in ordered if o.status == status)
              for status in ("killed", "timeout", "survived", "error")}
    print(f"{len(ordered)} mutations: {counts['killed']} killed, {counts['timeout']} killed by timeout, "
          f"{counts['survived']} survived, {counts['error']} errors; "
          f"{time.perf_counter() - started:.0f} s wall with --jobs {args.jobs}")
    return 0 if counts["survived"] == 0 and counts["error"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
