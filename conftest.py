"""Test-suite set-up shared by unit tests, doctests and nbval.

Notebook kernels inherit the environment, so setting the test-mode flag here tells every
notebook run by nbval that it runs under test (see ``rcm_edu.course.in_test_mode``).

``--other-code-paths`` (``make test-numerics``) runs the notebooks on other numeric code paths
than this machine's defaults, so that a stored output which holds only on this CPU fails here
and not on a student's machine:

- numpy without its AVX2/AVX-512 loops (``NPY_DISABLE_CPU_FEATURES=X86_V3``, when the CPU has
  them; numpy 2.x then falls back to its X86_V2 baseline loops for exp, log, tan, power, ...);
- a lower OpenBLAS kernel, ``OPENBLAS_CORETYPE=Sandybridge`` where the detected one uses AVX2 or
  AVX-512, else ``Prescott``; a value the machine set itself is kept (and then nothing is proved
  about BLAS: the default run used it too).

Every notebook's kernel (the one nbval runs the notebook in) is then asked what it uses; a
notebook whose kernel still runs on the default paths fails, and the terminal summary logs
what each kernel reported.

Notebooks in :data:`SLOW_NOTEBOOKS` are marked ``slow``: ``make test`` (its 5-minute budget) leaves them to
``make test-slow``; ``make test-numerics`` runs every notebook.
"""

import importlib.util
import json
import os

import pytest

from rcm_edu.course import TEST_MODE_VARIABLE

os.environ[TEST_MODE_VARIABLE] = "1"
collect_ignore = ["rcm_edu/__main__.py"]
# pytest-timeout (the [test] extra) reads pyproject's `timeout` and the tests' `timeout` marks. On a core install
# (`make test-core`: numpy, sympy, pytest) they are declared here instead, inert, so that warnings-as-errors does
# not refuse them as unknown.
TIMEOUT_PLUGIN_MISSING = importlib.util.find_spec("pytest_timeout") is None

#: Notebooks whose nbval run takes most of a minute (07 calibrates a camera from 20 rendered views, about 35 s).
SLOW_NOTEBOOKS = {"07_calibration.ipynb"}

NUMPY_FEATURE = "X86_V3"
AVX2_KERNELS = {"haswell", "zen", "skylakex", "cooperlake", "sapphirerapids"}
KERNEL_PROBE = """
import json as _json
import threadpoolctl as _threadpoolctl
from numpy._core._multiarray_umath import __cpu_features__ as _features
print(_json.dumps({
    "X86_V3": _features.get("X86_V3"),
    "openblas": [_i.get("architecture") for _i in _threadpoolctl.threadpool_info() if _i["internal_api"] == "openblas"],
}))
del _json, _threadpoolctl, _features
"""


def pytest_addoption(parser):
    parser.addoption("--other-code-paths", action="store_true",
                     help="run notebook kernels with numpy's X86_V3 loops off and a lower OpenBLAS kernel")
    if TIMEOUT_PLUGIN_MISSING:
        parser.addini("timeout", "pytest-timeout's limit per test, s (inert: pytest-timeout is not installed)")


def pytest_configure(config):
    if config.getoption("--other-code-paths"):
        config.pluginmanager.register(OtherCodePaths(), "other-code-paths")
    if TIMEOUT_PLUGIN_MISSING:
        config.addinivalue_line("markers", "timeout(seconds): pytest-timeout's limit (inert: it is not installed)")


def pytest_collection_modifyitems(items):
    for item in items:
        if item.path.suffix == ".ipynb" and item.path.name in SLOW_NOTEBOOKS:
            item.add_marker(pytest.mark.slow)


def openblas_architecture():
    """The OpenBLAS kernel this process's numpy uses (``None`` without OpenBLAS)."""
    import numpy  # noqa: F401  (loads numpy's OpenBLAS, which threadpoolctl then finds)
    import threadpoolctl

    found = [info.get("architecture") for info in threadpoolctl.threadpool_info() if info["internal_api"] == "openblas"]
    return found[0] if found else None


def lower_openblas_kernel(default):
    """A kernel at or below ``default`` that is not ``default``, or ``None`` if there is none."""
    if default is None or default.lower() in ("prescott", "katmai"):  # OpenBLAS names its Prescott kernel Katmai
        return None
    return "Sandybridge" if default.lower() in AVX2_KERNELS else "Prescott"


class OtherCodePaths:
    """Sets the environment notebook kernels start with, then proves each kernel took it."""

    def __init__(self):
        from numpy._core._multiarray_umath import __cpu_features__

        self.default_blas = openblas_architecture()
        self.numpy_off = bool(__cpu_features__.get(NUMPY_FEATURE))
        if self.numpy_off:
            disabled = os.environ.get("NPY_DISABLE_CPU_FEATURES", "").split()
            os.environ["NPY_DISABLE_CPU_FEATURES"] = " ".join([*disabled, NUMPY_FEATURE])
        self.blas_set_by_machine = "OPENBLAS_CORETYPE" in os.environ
        self.blas = None if self.blas_set_by_machine else lower_openblas_kernel(self.default_blas)
        if self.blas:
            os.environ["OPENBLAS_CORETYPE"] = self.blas
        self.seen = {}

    def settings(self):
        numpy_line = (f"NPY_DISABLE_CPU_FEATURES={os.environ['NPY_DISABLE_CPU_FEATURES']!r}" if self.numpy_off
                      else f"numpy: this CPU has no {NUMPY_FEATURE} loops to turn off")
        if self.blas_set_by_machine:
            blas_line = f"OPENBLAS_CORETYPE={os.environ['OPENBLAS_CORETYPE']} set by the machine: kept"
        elif self.blas:
            blas_line = f"OPENBLAS_CORETYPE={self.blas} (default kernel here: {self.default_blas})"
        else:
            blas_line = f"OpenBLAS: no kernel below {self.default_blas} to try"
        return [numpy_line, blas_line]

    def pytest_report_header(self):
        return ["other numeric code paths: " + "; ".join(self.settings())]

    @pytest.hookimpl(wrapper=True)
    def pytest_runtest_setup(self, item):
        yield
        kernel = getattr(item.parent, "kernel", None)
        notebook = item.parent.nodeid
        if kernel is None or notebook in self.seen:
            return
        report = self.seen[notebook] = ask(kernel, KERNEL_PROBE)
        problems = []
        if self.numpy_off and report["X86_V3"] is not False:
            problems.append(f"numpy still reports X86_V3 = {report['X86_V3']}")
        # Compared with the default, not with the name asked for: OpenBLAS 0.3.31 calls its Prescott kernel "Katmai".
        if self.blas and report["openblas"] in ([], [self.default_blas]):
            problems.append(f"OpenBLAS {report['openblas']} under OPENBLAS_CORETYPE={self.blas}, "
                            f"the default being {self.default_blas}")
        if problems:
            pytest.fail(f"{notebook}: the kernel is not on the other code paths: " + "; ".join(problems))

    def pytest_terminal_summary(self, terminalreporter):
        terminalreporter.section("other numeric code paths")
        for line in self.settings():
            terminalreporter.write_line(line)
        for notebook, report in self.seen.items():
            terminalreporter.write_line(f"{notebook}: in its kernel numpy X86_V3 = {report['X86_V3']}, "
                                        f"OpenBLAS kernel {report['openblas']}")


def ask(kernel, code, timeout=60):
    """Run ``code`` in an nbval kernel and return the JSON it prints, reading its messages to the end."""
    msg_id = kernel.kc.execute(code, store_history=False, allow_stdin=False)
    printed = []
    while True:
        msg = kernel.get_message("iopub", timeout=timeout)
        if msg["parent_header"].get("msg_id") != msg_id:
            continue
        if msg["msg_type"] == "stream":
            printed.append(msg["content"]["text"])
        elif msg["msg_type"] == "error":
            raise RuntimeError(f"the code-path probe failed in the kernel: {msg['content']['evalue']}")
        elif msg["msg_type"] == "status" and msg["content"]["execution_state"] == "idle":
            break
    kernel.await_reply(msg_id, timeout=timeout)
    return json.loads("".join(printed))
