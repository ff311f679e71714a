"""Exception types of the RTHT-RLT platform.

Every error a user can cause (a bad file, parameter or value) is an :class:`RltError` whose message is one
line that names the offending file, parameter or value. Nodes and the ``rlt`` command print that line and
exit non-zero instead of showing a traceback.
"""

from __future__ import annotations


def one_line(text: str) -> str:
    """``text`` with line breaks and other control characters written as escapes (``\\n``), so that an
    error naming a hostile file name, key or value still prints as one line."""
    if text.isprintable():
        return text
    return ''.join(c if c.isprintable() else repr(c)[1:-1] for c in text)


class RltError(Exception):
    """Base class of all errors that carry a one-line, user-facing message (made one line here, whatever
    the names and values in it hold)."""

    def __init__(self, *args: object) -> None:
        if len(args) == 1 and isinstance(args[0], str):
            args = (one_line(args[0]),)
        super().__init__(*args)


class ConfigError(RltError):
    """A configuration value is missing, malformed or out of range.

    Args:
        source: Where the value came from (a file path, a node name, ``"parameter"``).
        key: The parameter or key name, dotted for nesting.
        problem: What is wrong, in a few words, including the bad value.
    """

    def __init__(self, source: str, key: str, problem: str) -> None:
        self.source = source
        self.key = key
        self.problem = problem
        where = f'{source}: {key}' if key else source
        super().__init__(f'{where}: {problem}')


class GroundMotionError(RltError):
    """A ground-motion file is missing, malformed or inconsistent with its header."""

    def __init__(self, path: str, problem: str) -> None:
        self.path = path
        self.problem = problem
        super().__init__(f'{path}: {problem}')


class ModelError(RltError):
    """The numerical model cannot be built or has become invalid (e.g. it diverged)."""


class SafetyError(RltError):
    """A command or measurement violates a safety limit; the test must stop with the specimen at rest."""


class ProtocolError(RltError):
    """A message arrived out of sequence or inconsistent with the stream (a bug or a lost message)."""


class BagError(RltError):
    """A bag cannot be written or read: not a bag, unreadable, or without the graph's topics."""

    def __init__(self, path: str, problem: str) -> None:
        self.path = path
        self.problem = problem
        super().__init__(f'{path}: {problem}')


class ResumeError(RltError):
    """A run cannot be resumed from its results folder: not a results folder, a finished run, a changed case,
    or a record whose last accepted step cannot be found or does not agree with itself.

    Args:
        where: The folder, bag or file concerned.
        problem: What is wrong, naming the step, key or value.
    """

    def __init__(self, where: str, problem: str) -> None:
        self.where = where
        self.problem = problem
        super().__init__(f'{where}: {problem}')
