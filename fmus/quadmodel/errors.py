"""Errors raised by the model mathematics."""


class ModelError(ArithmeticError):
    """A model equation is evaluated where it is singular or undefined.

    The FMUs report ``condition`` with the error, as the FMI log category of its message
    (``fmus/fmu_block.py``), so the importer gets it without reading the text.

    Parameters
    ----------
    message : str
        What is wrong, with the values involved.
    condition : str, default ""
        Short name of the violated condition, e.g. ``"mu1 <= 0"``.
    time : float, optional
        Simulation time at which it happened, s, when the caller knows it.
    """

    def __init__(self, message: str, condition: str = "", time: float | None = None):
        super().__init__(message)
        self.message = message
        self.condition = condition
        self.time = time

    def __str__(self) -> str:
        if self.time is None:
            return self.message
        return f"t = {self.time:.6g} s: {self.message}"
