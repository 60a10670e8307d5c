"""Exception types raised by bcicore.

Every check on user input raises one of these with a message that names the argument,
what was expected and what was received, so a user can fix the call without reading code.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__all__ = [
    "BcicoreError",
    "ValidationError",
    "InputTypeError",
    "NotFittedError",
    "DataFormatError",
    "DataNotFoundError",
    "PluginError",
    "SkillStoreError",
    "MenuError",
    "PlantError",
    "StreamTimeoutError",
    "MissingDependencyError",
    "invalid",
]


class BcicoreError(Exception):
    """Base class of every exception bcicore raises on purpose."""


class ValidationError(BcicoreError, ValueError):
    """An argument has the wrong shape, dtype, range or content.

    Parameters
    ----------
    argument : str
        Name of the offending argument as the user wrote it.
    expected : str
        What the argument should have been.
    actual : object
        What it was (a value, a shape or a short description).
    """

    def __init__(self, argument: str, expected: str, actual: Any):
        self.argument = argument
        self.expected = expected
        self.actual = actual
        super().__init__(f"{argument}: expected {expected}, got {actual!r}")

    def __reduce__(self):  # keep exceptions picklable for multiprocessing workers
        return (type(self), (self.argument, self.expected, self.actual))


class InputTypeError(ValidationError, TypeError):
    """An argument holds elements of a type that cannot be read as numbers (a dict, an
    object); also a ``TypeError``, as Python and scikit-learn raise for such input."""


if TYPE_CHECKING:

    class NotFittedError(BcicoreError, ValueError, AttributeError):
        """A method that needs a fitted model was called before ``fit``."""


def _not_fitted_error() -> type:
    """Build :class:`NotFittedError` on first use, as a subclass of scikit-learn's.

    scikit-learn's tools (``check_estimator``, ``check_is_fitted`` users) catch their
    own ``NotFittedError``; subclassing it keeps them working, and building the class on
    first access keeps ``import bcicore`` from importing scikit-learn.
    """
    from sklearn.exceptions import NotFittedError as SklearnNotFittedError

    class NotFittedError(BcicoreError, SklearnNotFittedError):
        """A method that needs a fitted model was called before ``fit``.

        Also scikit-learn's ``NotFittedError`` (a ``ValueError`` and ``AttributeError``).
        """

    NotFittedError.__module__ = __name__
    NotFittedError.__qualname__ = "NotFittedError"  # picklable by reference
    return NotFittedError


def __getattr__(name: str) -> Any:
    if name == "NotFittedError":
        cls = _not_fitted_error()
        globals()["NotFittedError"] = cls
        return cls
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class DataFormatError(BcicoreError, ValueError):
    """A file's content does not follow its format (field or byte offset named)."""


class DataNotFoundError(BcicoreError, FileNotFoundError):
    """A data folder or recording is missing; the message says where to get it."""


class PluginError(BcicoreError, LookupError):
    """An unknown plugin kind or name, or a broken third-party entry point."""


class SkillStoreError(BcicoreError):
    """The skill store file is corrupt, foreign, or of an unsupported schema version."""


class MenuError(BcicoreError, ValueError):
    """A selection or interrupt that the menu's current state does not allow."""


class PlantError(BcicoreError, ValueError):
    """A command or configuration that a plant (robot) cannot carry out."""


class StreamTimeoutError(BcicoreError, TimeoutError):
    """A live stream was not found, or stopped sending, within the set time.

    The message names the stream that was looked for (name, type, source id).
    """


class MissingDependencyError(BcicoreError, ImportError):
    """An optional dependency is not installed; the message names the extra to install
    (e.g. ``pip install 'bcicore[brainflow]'``)."""


def invalid(argument: str, expected: str, actual: Any) -> ValidationError:
    """Build a :class:`ValidationError` (to be raised by the caller)."""
    return ValidationError(argument, expected, actual)
