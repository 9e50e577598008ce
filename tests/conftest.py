"""Shared test set-up: make the model package importable from a plain checkout."""
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for path in (ROOT / "fmus", ROOT):
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))

import pytest  # noqa: E402


def project_fmus(fmi: int = 2, native: bool = False, names=None) -> dict:
    """The project's FMUs in their default build folder (``build/fmus``, ``fmus3``, ``fmus-native``,
    ``fmus3-native``), built or reused by ``build_fmus.ensure_built``: rebuilt only when their inputs
    changed, and once however many test workers (pytest-xdist) ask at the same moment (the folder's
    build lock). The run commands of the CLI tests use the same folders. Returns {name: Path}."""
    import build_fmus

    return build_fmus.ensure_built(names=names, fmi=fmi, native=native)


@pytest.fixture(scope="session")
def real_fmus() -> dict:
    """The project's FMI 2.0 pythonfmu FMUs (``project_fmus()``): {name: Path}."""
    return project_fmus()


@pytest.fixture(scope="session")
def real_fmus3() -> dict:
    """The project's FMI 3.0 pythonfmu FMUs (``project_fmus(3)``): {name: Path}."""
    return project_fmus(3)


@pytest.fixture(scope="session")
def built_fmus():
    """``built_fmus(fmi=2, native=False, names=None)``: ``project_fmus`` as a fixture."""
    return project_fmus
