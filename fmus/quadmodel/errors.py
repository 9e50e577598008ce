"""Errors raised by the model mathematics."""


class ModelError(ArithmeticError):
    """A model equation is evaluated where it is singular or undefined.

    Attributes:
        condition: short name of the violated condition, e.g. ``"mu1 <= 0"``.
        time: simulation time [s] at which it happened, when the caller knows it (else None).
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
