"""Errors raised for invalid parameters and inputs, each naming the offending variable."""

from __future__ import annotations


class ParameterError(ValueError):
    """An invalid parameter value or an inconsistent combination.

    Attributes:
        name: the parameter blamed (an interface variable name).
        value: its value (interface units).
        valid_range: the valid range or condition, as text.
    """

    def __init__(self, name: str, value, valid_range: str, reason: str = "out of range"):
        self.name, self.value, self.valid_range = name, value, valid_range
        super().__init__(f"parameter {name} = {value:g} is invalid: {reason}; valid range: {valid_range}")


class InputError(ValueError):
    """A non-finite input value; the model state was left unchanged.

    Attributes:
        name: the input variable.
        value: its value.
    """

    def __init__(self, name: str, value):
        self.name, self.value = name, value
        super().__init__(f"input {name} = {value!r} is not finite; the step was rejected and the state is unchanged")
