"""Shared test set-up: make the model package importable from a plain checkout."""
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for path in (ROOT / "fmus", ROOT):
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def real_fmus(tmp_path_factory) -> dict:
    """The project's FMUs, built once per test session into a temporary folder: {name: Path}."""
    import build_fmus

    out = tmp_path_factory.mktemp("fmus")
    names = [name for name, present in build_fmus.available().items() if present]
    return dict(zip(names, build_fmus.build(names, out)))
