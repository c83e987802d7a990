"""A scene's parameters: name, type, default, range or choices, units.

Values arrive as text (``ekflow scene NAME --set nx=50``), as YAML scalars (campaigns) or as
Python objects (tests); :meth:`Parameter.validate` turns each into the one declared type or
refuses it with a one-line message that names the parameter and what is allowed.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from solver.registry import did_you_mean

KINDS = (int, float, str, bool)

# Text that means "let the scene derive it", accepted only where the default is None.
DERIVED_WORDS = ("auto", "none", "null")
TRUE_WORDS = ("true", "yes", "on", "1")
FALSE_WORDS = ("false", "no", "off", "0")


class ParameterError(ValueError):
    """A parameter value that is not allowed; the message is one line naming the parameter."""


def format_number(value: float | int) -> str:
    """Shortest faithful text of a number: ``100`` for 100.0, ``0.01``, ``1e-06``."""
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e16:
        return str(int(value))
    return repr(value) if isinstance(value, float) else str(value)


def _format_value(value: Any) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, numbers.Real):
        return format_number(value)
    return str(value)


@dataclass(frozen=True)
class Parameter:
    """One parameter of a scene.

    Parameters
    ----------
    name
        The name used in ``--set name=value``, campaign files and the dataset's ``parameters``.
    kind
        ``int``, ``float``, ``str`` or ``bool``.
    default
        The value when none is given; ``None`` means the scene derives it in
        :meth:`Scene.resolve` (for example ``dt`` from the stability limits).
    description
        One line for ``ekflow scenes``.
    minimum, maximum
        Inclusive bounds of numeric parameters (``None``: unbounded).
    choices
        The allowed values of a ``str`` or ``int`` parameter.
    units
        UDUNITS text of the value, ``"1"`` for dimensionless.
    exclusive_minimum
        When true the minimum itself is refused (``Re > 0`` rather than ``Re >= 0``).
    none_means
        What a ``None`` default stands for, shown by :meth:`describe` (``steady_tol``: "off,
        run to t_end").
    """

    name: str
    kind: type
    default: Any
    description: str
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple | None = None
    units: str = "1"
    exclusive_minimum: bool = False
    none_means: str = "derived by the scene"

    def __post_init__(self) -> None:
        # A scene with a malformed parameter is a programming error: fail at import, loudly.
        if self.kind not in KINDS:
            raise TypeError(f"parameter {self.name!r}: kind must be int, float, str or bool, got {self.kind!r}")
        if self.choices is not None:
            object.__setattr__(self, "choices", tuple(self.choices))
            if not self.choices:
                raise TypeError(f"parameter {self.name!r}: choices must not be empty")
        if self.default is not None:
            object.__setattr__(self, "default", self.validate(self.default))

    @property
    def derived_by_scene(self) -> bool:
        """True when the default is ``None``: worked out by the scene, or the feature is off."""
        return self.default is None

    def validate(self, value: Any) -> Any:
        """Coerce ``value`` to this parameter's type and check it against its range or choices.

        Parameters
        ----------
        value
            A value of the declared type, or its text (``"0.5"``, ``"true"``, ``"50"``); for a
            parameter whose default is ``None``, also ``None``, ``"none"`` or ``"auto"``.

        Returns
        -------
        Any
            The typed value (``None`` when the default ``None`` is asked for).

        Raises
        ------
        ParameterError
            One line naming the parameter and the allowed type, range or values.
        """
        if value is None or (
            self.derived_by_scene and isinstance(value, str) and value.strip().lower() in DERIVED_WORDS
        ):
            if self.derived_by_scene:
                return None
            raise ParameterError(f"parameter {self.name!r} needs a value; allowed: {self._allowed()}")
        typed = self._coerce(value)
        self._check_allowed(typed)
        return typed

    def describe(self) -> str:
        """One line: ``"Re: float, default 100, range [0.01, 1000]"``, ``"scheme: str, default
        implicit2, one of explicit, implicit1, implicit2"``."""
        default = f"none ({self.none_means})" if self.derived_by_scene else _format_value(self.default)
        text = f"{self.name}: {self.kind.__name__}, default {default}"
        if self.choices is not None:
            text += f", one of {', '.join(_format_value(choice) for choice in self.choices)}"
        elif self._range() is not None:
            text += f", range {self._range()}"
        return text

    def _coerce(self, value: Any) -> Any:
        if self.kind is bool:
            return self._coerce_bool(value)
        if self.kind is str:
            if not isinstance(value, str):
                raise self._error(value, f"is not text; allowed: {self._allowed()}")
            return value.strip()
        # numpy's bool is not a numbers.Number, Python's is: refuse both, a flag is not a count.
        if isinstance(value, (bool, np.bool_)):
            raise self._error(value, f"is a bool, not {self.kind.__name__}; allowed: {self._allowed()}")
        if isinstance(value, str):
            number = self._parse_number(value)
        elif isinstance(value, numbers.Real):
            number = value
        else:
            raise self._error(value, f"is not a number; allowed: {self._allowed()}")
        if not math.isfinite(float(number)):
            raise self._error(value, f"is not finite; allowed: {self._allowed()}")
        if self.kind is float:
            return float(number)
        if isinstance(number, numbers.Integral):
            return int(number)
        if float(number).is_integer():
            # 1e3 or 50.0 from a YAML file is an integer written as a float: accept it.
            return int(number)
        raise self._error(value, f"is not an integer; allowed: {self._allowed()}")

    def _parse_number(self, text: str) -> float | int:
        stripped = text.strip()
        try:
            return int(stripped)
        except ValueError:
            pass
        try:
            return float(stripped)
        except ValueError:
            raise self._error(text, f"is not a number; allowed: {self._allowed()}") from None

    def _coerce_bool(self, value: Any) -> bool:
        if isinstance(value, (bool, np.bool_)):
            return bool(value)
        if isinstance(value, str):
            word = value.strip().lower()
            if word in TRUE_WORDS:
                return True
            if word in FALSE_WORDS:
                return False
        raise self._error(value, "is not a bool; allowed: true, false")

    def _check_allowed(self, value: Any) -> None:
        if self.choices is not None:
            if value not in self.choices:
                hint = did_you_mean(value, [str(choice) for choice in self.choices])
                raise self._error(value, f"is not allowed{hint}; allowed: {self._allowed()}")
            return
        if self.kind not in (int, float):
            return
        below = self.minimum is not None and (
            value <= self.minimum if self.exclusive_minimum else value < self.minimum
        )
        above = self.maximum is not None and value > self.maximum
        if below or above:
            raise self._error(value, f"is out of range; allowed: {self._allowed()}")

    def _range(self) -> str | None:
        if self.minimum is None and self.maximum is None:
            return None
        if self.minimum is None:
            return f"<= {format_number(self.maximum)}"
        low = format_number(self.minimum)
        if self.maximum is None:
            return f"> {low}" if self.exclusive_minimum else f">= {low}"
        opening = "(" if self.exclusive_minimum else "["
        return f"{opening}{low}, {format_number(self.maximum)}]"

    def _allowed(self) -> str:
        if self.choices is not None:
            allowed = ", ".join(_format_value(choice) for choice in self.choices)
        elif self.kind is bool:
            allowed = "true, false"
        elif self._range() is not None:
            allowed = f"{self.kind.__name__} {self._range()}"
        elif self.kind in (int, float):
            allowed = f"finite {self.kind.__name__}"
        else:
            allowed = "text"
        return allowed + (f" or none ({self.none_means})" if self.derived_by_scene else "")

    def _error(self, value: Any, problem: str) -> ParameterError:
        if isinstance(value, str):
            shown = repr(" ".join(value.split()))  # a newline in the value must not break the line
        elif isinstance(value, (numbers.Real, np.bool_)):
            shown = _format_value(value)
        else:
            shown = " ".join(repr(value).split())
        return ParameterError(f"parameter {self.name!r} = {shown} {problem}")
