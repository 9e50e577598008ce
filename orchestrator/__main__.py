"""``python -m orchestrator``: see orchestrator.cli."""
from .cli import main

if __name__ == "__main__":    # guarded: sweep workers (spawn) import this module again
    raise SystemExit(main())
