"""Shared test set-up: make the model package importable from a plain checkout."""
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for path in (ROOT / "fmus", ROOT):
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))
