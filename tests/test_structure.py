"""The package's shape, held by tests: how long a class is, what code repeats, what each layer imports.

Issue 15 took the pipelines out of the widgets; these guards keep the code that way (CONTRIBUTING.md says why):

- no class in ``rcm_edu/`` is longer than :data:`MAX_CLASS_LINES` lines;
- no block of :data:`REPEAT_LINES` or more identical lines (stripped, non-blank, import statements left out)
  stands twice in ``rcm_edu/``, generated code apart;
- the pure-maths floor (:data:`FLOOR`) imports only the standard library, numpy, sympy and other floor modules,
  so that it runs on ``pip install -e .`` alone and never starts a simulator, a viewer or a widget.

Each guard is a function of source text, shown able to fail on a small synthetic source. The allowlists name
today's offenders; an entry that no longer offends, or a class that grew, fails too, so the lists only shrink.
Only the standard library and pytest: ``make test-core`` runs this file as well.
"""

import ast
import re
import subprocess
import sys
from collections import defaultdict
from pathlib import Path
from typing import NamedTuple

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "rcm_edu"
#: The longest a class may be, in lines (from its ``class`` line to its last line).
MAX_CLASS_LINES = 300
#: How many identical lines in a row make a repeated block.
REPEAT_LINES = 6
#: Written by ``make generate`` from the sympy derivation: it restates the derivation by design.
GENERATED = {"_generated.py"}

#: Classes allowed past MAX_CLASS_LINES, with their length (lines): none since issue 15 split the last ones. An entry
#: is a debt with its size: it may shrink, not grow, and must go once the class fits.
LONG_CLASSES: dict[str, int] = {}
#: Repeated blocks allowed ("file ~ file: first line" -> lines in the block), on the same terms: none.
REPEATED_BLOCKS: dict[str, int] = {}

#: The pure-maths floor: modules of rcm_edu that import no simulator, viewer or widget (CONTRIBUTING.md). A package
#: named here (rcm_edu/NAME/) brings all its modules.
FLOOR = ("errors", "validation", "params", "_generated", "symbolic", "kinematics", "camera", "frame", "frustum",
         "scene", "linkage", "robot", "control", "query", "imperfect")
#: The third-party packages the floor may import: pyproject's ``[project] dependencies``.
FLOOR_DEPENDENCIES = {"numpy", "sympy"}
#: What importing the floor must not load (the simulator, the viewer, the widgets and the other extras).
HEAVY = ("pybullet", "ipywidgets", "ipyevents", "meshcat", "zmq", "tornado", "IPython", "sklearn", "PIL",
         "matplotlib")


def package_sources() -> dict[str, str]:
    """The text of every module of rcm_edu, by its path relative to the package folder (``"sim.py"``)."""
    return {path.relative_to(PACKAGE).as_posix(): path.read_text() for path in sorted(PACKAGE.rglob("*.py"))}


def module_name(path: str) -> str:
    """The dotted name below rcm_edu of the module at ``path`` (relative to the package folder).

    >>> module_name("sim.py"), module_name("control/actuators.py"), module_name("control/__init__.py")
    ('sim', 'control.actuators', 'control')
    """
    parts = path.removesuffix(".py").split("/")
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def floor_sources() -> dict[str, tuple[str, str]]:
    """The floor's modules: dotted name -> (path, text), every module of a floor package included."""
    return {module_name(path): (path, text) for path, text in package_sources().items()
            if module_name(path).split(".")[0] in FLOOR}


# --- guard 1: class length -------------------------------------------------------------------------------------


def long_classes(sources: dict[str, str], limit: int = MAX_CLASS_LINES) -> dict[str, int]:
    """``"file:Class"`` -> length in lines of each class (nested ones too) longer than ``limit``.

    >>> long_classes({"m.py": "class A:\\n    x = 1\\n    y = 2\\n"}, limit=2)
    {'m.py:A': 3}
    """
    found = {}
    for name, text in sources.items():
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ClassDef) and node.end_lineno - node.lineno + 1 > limit:
                found[f"{name}:{node.name}"] = node.end_lineno - node.lineno + 1
    return found


# --- guard 2: repeated blocks ----------------------------------------------------------------------------------


class Block(NamedTuple):
    """Lines ``first_a..`` of ``file_a`` stand again from line ``first_b`` of ``file_b`` (``lines`` code lines)."""

    file_a: str
    first_a: int
    file_b: str
    first_b: int
    lines: int
    text: str  # the block's first line, stripped

    @property
    def key(self) -> str:
        return f"{self.file_a} ~ {self.file_b}: {self.text}"


def code_lines(source: str) -> list[tuple[int, str]]:
    """``(line number, stripped text)`` of each non-blank line that is not part of an import statement.

    >>> code_lines("import os\\n\\nx = os.sep  \\n")
    [(3, 'x = os.sep')]
    """
    imports = {line for node in ast.walk(ast.parse(source)) if isinstance(node, (ast.Import, ast.ImportFrom))
               for line in range(node.lineno, node.end_lineno + 1)}
    return [(i, line.strip()) for i, line in enumerate(source.splitlines(), 1) if line.strip() and i not in imports]


def repeated_blocks(sources: dict[str, str], size: int = REPEAT_LINES) -> list[Block]:
    """Every pair of places sharing ``size`` or more identical code lines in a row, one :class:`Block` a longest run.

    A run that overlaps itself in one file (seven equal lines hold two overlapping runs of six) is one block of
    repeated lines, not a repeated block.
    """
    lines = {name: code_lines(text) for name, text in sources.items()}
    places = defaultdict(list)
    for name, found in lines.items():
        for k in range(len(found) - size + 1):
            places[tuple(text for _, text in found[k:k + size])].append((name, k))
    pairs = set()
    for where in places.values():
        for i, (a, ka) in enumerate(where):
            pairs.update((a, ka, b, kb) for b, kb in where[i + 1:] if a != b or kb - ka >= size)
    blocks = []
    for a, ka, b, kb in sorted(pairs):
        if (a, ka - 1, b, kb - 1) in pairs:
            continue  # inside a longer run, counted from its start
        extra = 0
        while (a, ka + extra + 1, b, kb + extra + 1) in pairs:
            extra += 1
        blocks.append(Block(a, lines[a][ka][0], b, lines[b][kb][0], size + extra, lines[a][ka][1]))
    return blocks


# --- guard 3: the floor's imports ------------------------------------------------------------------------------


def imported_modules(source: str, module: str) -> set[str]:
    """Absolute names of the modules that ``source``, the text of ``rcm_edu.<module>``, imports anywhere in it
    (an import inside a function counts: it runs the day the function does).

    >>> sorted(imported_modules("import numpy as np\\nfrom . import _generated\\nfrom .params import X", "kin"))
    ['numpy', 'rcm_edu._generated', 'rcm_edu.params']
    """
    package = f"rcm_edu.{module}".rsplit(".", 1)[0].split(".")  # a package's __init__: pass "name.__init__"
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = ".".join(package[:len(package) - node.level + 1]) if node.level else ""
            full = ".".join(part for part in (base, node.module) if part)
            from_package = node.module is None or full == "rcm_edu"  # `from . import x`: x may be a module
            names.update([f"{full}.{alias.name}" for alias in node.names] if from_package else [full])
    return names


def floor_violations(source: str, module: str) -> list[str]:
    """The modules ``rcm_edu.<module>`` imports that the floor may not: anything but the standard library,
    :data:`FLOOR_DEPENDENCIES` and other :data:`FLOOR` modules.

    >>> floor_violations("import math\\nfrom .sim import RCMSim", "camera")
    ['rcm_edu.sim']
    """
    bad = []
    for name in sorted(imported_modules(source, module)):
        top, _, rest = name.partition(".")
        if top == "rcm_edu":
            if rest.split(".")[0] not in FLOOR:
                bad.append(name)
        elif top not in sys.stdlib_module_names and top not in FLOOR_DEPENDENCIES:
            bad.append(name)
    return bad


# --- the allowlists ----------------------------------------------------------------------------------------------


def allowlist_problems(found: dict[str, int], allowed: dict[str, int], what: str) -> list[str]:
    """What is wrong between the offenders ``found`` and the ``allowed`` ones (name -> lines): a new offender,
    an allowed one that grew, an allowed one that no longer offends (then its entry must go).

    >>> allowlist_problems({"a.py:A": 310, "b.py:B": 400}, {"b.py:B": 350, "c.py:C": 320}, "class")
    ['a.py:A: a class of 310 lines', 'b.py:B: grew from 350 to 400 lines', 'c.py:C: no longer a class over the \
limit: remove it from the allowlist']
    """
    problems = []
    for name, lines in sorted(found.items()):
        if name not in allowed:
            problems.append(f"{name}: a {what} of {lines} lines")
        elif lines > allowed[name]:
            problems.append(f"{name}: grew from {allowed[name]} to {lines} lines")
    problems += [f"{name}: no longer a {what} over the limit: remove it from the allowlist"
                 for name in sorted(set(allowed) - set(found))]
    return problems


# --- the guards on the package -----------------------------------------------------------------------------------


def test_no_class_is_longer_than_the_limit_but_the_allowlisted_ones():
    problems = allowlist_problems(long_classes(package_sources()), LONG_CLASSES, "class")
    assert not problems, f"classes over {MAX_CLASS_LINES} lines: split them (CONTRIBUTING.md):\n" + "\n".join(problems)


def test_no_block_of_code_is_repeated_but_the_allowlisted_ones():
    sources = {name: text for name, text in package_sources().items() if name not in GENERATED}
    blocks, found = repeated_blocks(sources), {}
    for block in blocks:
        found[block.key] = max(found.get(block.key, 0), block.lines)
    places = [f"  {b.file_a}:{b.first_a} ~ {b.file_b}:{b.first_b} ({b.lines} lines)" for b in blocks]
    problems = allowlist_problems(found, REPEATED_BLOCKS, "repeated block")
    assert not problems, "\n".join(problems + ["all repeated blocks:"] + places)


@pytest.mark.parametrize("module", sorted(floor_sources()))
def test_the_floor_imports_only_the_standard_library_numpy_sympy_and_itself(module):
    path, source = floor_sources()[module]
    relative_to = f"{module}.__init__" if path.endswith("__init__.py") else module  # what `from . import` means
    assert floor_violations(source, relative_to) == []


def test_importing_the_floor_loads_no_simulator_viewer_or_widget():
    # The AST check above reads the text; this one runs it, in a fresh interpreter, to see what really loads.
    modules = sorted(floor_sources())
    code = (f"import importlib, sys\nfor m in {modules!r}:\n    importlib.import_module('rcm_edu.' + m)\n"
            f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_make_test_core_runs_the_doctests_of_the_whole_floor():
    makefile = (PACKAGE.parent / "Makefile").read_text().replace("\\\n", " ")  # continued lines joined
    listed = next(line for line in makefile.splitlines() if line.startswith("CORE_MODULES :="))
    assert sorted(name.removesuffix(".py") for name in listed.split(":=")[1].split()) == sorted(FLOOR)


def layer_table(markdown: str) -> dict[str, set[str]]:
    """The table of CONTRIBUTING.md's layers: layer -> the module names (in backticks) of its row.

    >>> row = "| **floor**: pure maths | `params`, `control` (a package) | numpy |"
    >>> {layer: sorted(names) for layer, names in layer_table("| a | b | c |\\n|---|---|---|\\n" + row).items()}
    {'floor': ['control', 'params']}
    """
    rows = {}
    for line in re.sub(r"<!--.*?-->", "", markdown, flags=re.S).splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        names = set(re.findall(r"`([\w.]+)`", cells[1])) if len(cells) == 3 else set()
        if names:
            rows[re.sub(r"\*\*(.*?)\*\*.*", r"\1", cells[0])] = names
    return rows


def test_contributing_names_every_module_in_one_layer_and_the_floor_as_guarded():
    table = layer_table((PACKAGE.parent / "CONTRIBUTING.md").read_text())
    listed = [name for names in table.values() for name in names]
    modules = {module_name(path).split(".")[0] for path in package_sources()} - {""}
    assert sorted(listed) == sorted(set(listed)), "a module stands in two layers"
    assert set(listed) == modules - {"__init__"}, "CONTRIBUTING.md's layer table does not match rcm_edu/"
    assert table["floor"] == set(FLOOR)


def readme_layout_modules(text: str) -> set[str]:
    """The modules of rcm_edu the README's layout table names: ``rcm_edu/x.py`` and, after it in the same cell,
    bare ``y.py``; ``rcm_edu/pkg/`` names a package.

    >>> sorted(readme_layout_modules("## Layout\\n| `rcm_edu/a.py`, `b.py` | x |\\n| `rcm_edu/c/` | y |\\n## License"))
    ['a', 'b', 'c']
    """
    table = text[text.index("## Layout"):text.index("## License")]
    names = set()
    for row in table.splitlines():
        cell = row.split("|")[1] if row.startswith("|") else ""
        if "rcm_edu/" not in cell:
            continue
        names.update(re.findall(r"`(?:rcm_edu/)?(\w+)\.py`", cell))
        names.update(re.findall(r"`rcm_edu/(\w+)/`", cell))
    return names


def test_the_readme_layout_table_names_every_module():
    modules = {module_name(path).split(".")[0] for path in package_sources()} - {"", "__init__"}
    named = readme_layout_modules((PACKAGE.parent / "README.md").read_text())
    assert named == modules, f"README's layout: missing {sorted(modules - named)}, extra {sorted(named - modules)}"


# --- each guard can fail ---------------------------------------------------------------------------------------


def test_the_class_guard_sees_a_class_one_line_too_long():
    body = "    x = 1\n" * (MAX_CLASS_LINES - 1)
    assert long_classes({"ok.py": "class Fits:\n" + body}) == {}
    nested = "def f():\n    class TooLong:\n" + "    " + body.replace("\n", "\n    ").rstrip() + "\n        y = 2\n"
    assert long_classes({"big.py": "class TooLong:\n" + body + "    y = 2\n", "nested.py": nested}) == {
        "big.py:TooLong": MAX_CLASS_LINES + 1, "nested.py:TooLong": MAX_CLASS_LINES + 1}


def test_the_repeat_guard_sees_six_shared_lines_and_not_five():
    six = "".join(f"    total = total + {i}\n" for i in range(6))
    a = "import os\nimport sys\n\n\ndef f(total):\n" + six + "    return total\n"
    b = "import os\nimport sys\n\n\ndef g(total):\n" + six.replace("    ", "        ") + "        return -total\n"
    blocks = repeated_blocks({"a.py": a, "b.py": b})
    # The repeated imports and the def lines do not count; indentation does not hide a copy.
    assert blocks == [Block("a.py", 6, "b.py", 6, 6, "total = total + 0")]
    five = {"a.py": a.replace("    total = total + 5\n", "    total = -total\n"), "b.py": b}
    assert repeated_blocks(five) == []


def test_the_repeat_guard_reports_one_block_per_run_and_finds_copies_in_one_file():
    run = "".join(f"y{i} = x + {i}\n" for i in range(9))
    blocks = repeated_blocks({"m.py": run + "z = 0\n" + run, "n.py": "w = 1\n" * 7})
    # Seven equal lines overlap themselves: one block of repeated lines, not a repeated block.
    assert blocks == [Block("m.py", 1, "m.py", 11, 9, "y0 = x + 0")]


def test_the_floor_guard_sees_a_heavy_import_even_inside_a_function():
    assert floor_violations("import math\nimport numpy as np\nfrom .params import RCMParams\n", "camera") == []
    lazy = "def render():\n    import pybullet\n    from .sim import RCMSim\n"
    assert floor_violations(lazy, "scene") == ["pybullet", "rcm_edu.sim"]
    assert floor_violations("from rcm_edu import viz\nimport meshcat.geometry as g\n", "params") == [
        "meshcat.geometry", "rcm_edu.viz"]
    # In a floor package: `..` is rcm_edu, `.` the package, whose own modules are floor modules.
    package = "from ..errors import InputError\nfrom .metrics import Response\nfrom ..app import ClickApp\n"
    assert floor_violations(package, "control.controllers") == ["rcm_edu.app"]
    assert floor_violations("from . import metrics\n", "control.__init__") == []


def test_the_allowlists_can_only_shrink():
    assert allowlist_problems({"a": 320}, {"a": 320}, "class") == []
    assert allowlist_problems({"a": 321}, {"a": 320}, "class") == ["a: grew from 320 to 321 lines"]
    assert allowlist_problems({}, {"a": 320}, "class") == ["a: no longer a class over the limit: remove it from the "
                                                           "allowlist"]
