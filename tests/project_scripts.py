"""The project's scripts (``scripts/*.py``, no package) as modules the tests can import."""

import functools
import importlib.util
from pathlib import Path

SCRIPTS = Path(__file__).resolve().parent.parent / "scripts"


@functools.cache
def script(name: str):
    """The module ``scripts/<name>.py``, loaded once."""
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
