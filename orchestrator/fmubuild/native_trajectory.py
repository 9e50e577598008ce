"""The native C of the Trajectory block (see native_codegen): placeholder until it is written."""
from __future__ import annotations

__all__ = ["trajectory"]


def trajectory():
    """The Trajectory block's code.

    Raises
    ------
    NotImplementedError
        Always, for now.
    """
    raise NotImplementedError("the native Trajectory block is not generated yet")
