"""The mutation tool (tools/mutate.py) and its list: the list cannot rot, and a pass means what it says.

A full mutation pass is a developer's habit (README, Tests), not part of CI. What CI checks
here: the list parses, every snippet occurs exactly once in the current tree, every
selection names tests that exist, and the machinery judges correctly -- a real mutation
from the list is applied to a copy (never to this tree) and killed by its selection, a
mutation that breaks ``import cosim`` is killed (so the copy's sources, not an installed
robocosim, are what its tests import), and a mutation no test can see survives.
"""
from __future__ import annotations

import hashlib
import importlib.util
import re
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("mutate", ROOT / "tools" / "mutate.py")
mutate = importlib.util.module_from_spec(_spec)
sys.modules["mutate"] = mutate
_spec.loader.exec_module(mutate)

MUTATIONS = mutate.load_mutations()
needs_git = pytest.mark.skipif(shutil.which("git") is None or not (ROOT / ".git").exists(),
                               reason="copies of the tree are made from what git lists")

#: the mistakes issue 14 names, by the file each lives in: each must be on the list
NAMED_FILES = {"controller_models/computed_torque.py", "cosim/analysis/metrics.py", "cosim/fmu/build.py", "cosim/engine/fmu_info.py",
               "cosim/io/results.py", "plant_models/integrators.py", "cosim/engine/master.py"}


def test_the_list_parses_and_every_snippet_occurs_exactly_once():
    assert len(MUTATIONS) >= 60
    for mutation in MUTATIONS:
        mutation.check(ROOT)  # ListError unless found exactly once
    assert NAMED_FILES <= {m.file for m in MUTATIONS if m.named}


def test_every_selection_names_tests_that_exist():
    for mutation in MUTATIONS:
        arguments = iter(mutation.tests)
        for argument in arguments:
            if argument in ("-k", "-m"):
                next(arguments)  # an expression, not a path
                continue
            if argument.startswith("-"):
                continue
            file, _, name = argument.partition("::")
            assert (ROOT / file).exists(), (mutation.id, argument)
            if name:
                function = re.sub(r"\[.*\]$", "", name.split("::")[-1])
                assert re.search(rf"^\s*def {re.escape(function)}\(", (ROOT / file).read_text(), re.MULTILINE), \
                    (mutation.id, argument)


def test_a_snippet_not_found_exactly_once_is_an_error_of_the_list(tmp_path):
    (tmp_path / "m.py").write_text("x = 1\nx = 1\n")
    twice = mutate.Mutation("twice", "m.py", "x = 1", "x = 2", "d", ("tests",))
    absent = mutate.Mutation("absent", "m.py", "y = 1", "y = 2", "d", ("tests",))
    for mutation, count in ((twice, 2), (absent, 0)):
        with pytest.raises(mutate.ListError, match=f"occurs {count} times"):
            mutation.apply(tmp_path)
    assert (tmp_path / "m.py").read_text() == "x = 1\nx = 1\n"


def test_a_bad_list_is_refused_with_one_line(tmp_path):
    path = tmp_path / "list.toml"
    path.write_text('[[mutation]]\nid = "a"\nfile = "f"\noriginal = "x"\nreplacement = "x"\n'
                    'description = "d"\ntests = "t"\n')
    with pytest.raises(mutate.ListError, match="must differ"):
        mutate.load_mutations(path)
    path.write_text('[[mutation]]\nid = "a"\nfile = "f"\noriginal = "x"\n')
    with pytest.raises(mutate.ListError, match="missing keys"):
        mutate.load_mutations(path)


def test_check_and_list_on_the_command_line(capsys):
    assert mutate.main(["--check"]) == 0
    assert f"{len(MUTATIONS)} mutations, every snippet found exactly once" in capsys.readouterr().out
    assert mutate.main(["--list"]) == 0
    assert mutate.main(["--only", "no-such-mutation"]) == 2


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _run(mutation, timeout: float = 600.0):
    return mutate.run_mutation(mutation, ROOT, mutate.tree_files(ROOT), sys.executable, timeout)


@needs_git
def test_a_mutation_of_the_list_is_applied_to_a_copy_and_killed_by_its_selection():
    mutation = next(m for m in MUTATIONS if m.id == "units-degree-factor")
    before = _digest(ROOT / mutation.file)
    outcome = _run(mutation)
    assert outcome.status == "killed", outcome.output[-3000:]
    assert outcome.first_failure.startswith("tests/core/test_units.py::")
    assert _digest(ROOT / mutation.file) == before  # this tree is never touched


@needs_git
def test_a_mutation_that_breaks_import_cosim_is_killed():
    """If an installed robocosim (an editable install of this or another checkout) shadowed
    the copy, the copy's broken ``cosim`` would not be imported and this would survive."""
    broken = mutate.Mutation("broken-import", "cosim/__init__.py", '"""Everything that knows about FMI',
                             'raise ImportError("mutated copy")\n"""Everything that knows about FMI',
                             "cosim cannot be imported", ("tests/core/test_units.py",))
    outcome = _run(broken)
    assert outcome.status == "killed", outcome.output[-3000:]
    assert "mutated copy" in outcome.output


@needs_git
def test_a_mutation_no_test_can_see_survives():
    unseen = mutate.Mutation("docstring", "cosim/core/units.py", "Unit strings in the FMI/Modelica spelling",
                             "Unit strings in the FMI or Modelica spelling", "a docstring edit",
                             ("tests/core/test_units.py",))
    outcome = _run(unseen)
    assert outcome.status == "survived", outcome.output[-3000:]
