"""OpenSeesPy in this process, and the user's model file as it is run.

Importing OpenSees (with a one-line error saying how to make it importable), capturing its own output
(``opserr``) so that it never mixes with a one-line error, running the model file for its ``build(ops)``,
the ``ops`` module as ``build`` sees it (its analysis commands noted, a failing command named), and the
wording of OpenSees' errors. Nothing here knows the hybrid test: :mod:`rlt_numerical.opensees_setup` takes
over the model ``build`` left, :mod:`rlt_numerical.opensees_model` runs it.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import re
import runpy
import tempfile
from pathlib import Path
from types import ModuleType
from typing import Any

from rlt_common.errors import ConfigError, ModelError

#: Commands of ``build`` that concern the analysis, noted when it ran them (the backend owns the analysis).
ANALYSIS_COMMANDS = frozenset({'analysis', 'analyze', 'integrator', 'loadConst', 'setTime', 'eigen', 'wipeAnalysis',
                               'algorithm', 'system', 'test', 'constraints', 'numberer'})


def _quiet_exit() -> None:
    """OpenSees prints 'Process 0 Terminating' from a C++ destructor after Python has finished: point the
    process's stdout and stderr at /dev/null once Python's own output is flushed, so that a one-line error
    stays the last line."""
    import sys
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    os.dup2(null, 2)


def import_opensees() -> ModuleType:
    """``openseespy.opensees``, or a one-line :class:`ModelError` saying how to make it importable."""
    try:
        import openseespy.opensees as ops  # noqa: PLC0415 (optional dependency)
        atexit.register(_quiet_exit)
    except (ImportError, RuntimeError) as exc:
        lib = ''
        try:
            import importlib.util
            spec = importlib.util.find_spec('openseespylinux')
            if spec and spec.origin:
                lib = str(Path(spec.origin).parent / 'lib')
        except (ImportError, ValueError):
            pass
        hint = (f'put its bundled libraries on LD_LIBRARY_PATH ({lib}; scripts/env.sh does) or install libblas3 '
                'liblapack3' if lib else 'run scripts/setup.sh (installs openseespy)')
        raise ModelError(f'OpenSeesPy cannot be imported ({exc}): {hint}') from exc
    OUTPUT.capture(ops)
    return ops


class OpenSeesOutput:
    """OpenSees' own output (``opserr``: warnings, errors), captured into a file of this process
    (``logFile FILE -noEcho``, a temporary file unlinked as soon as OpenSees has opened it) so that it never
    mixes with a one-line error, and handed over as lines.

    OpenSees ends some messages without a line break ("... VERY SLOW. Consider using the default eigen
    solver.WARNING ..."): a message that starts mid-line is split onto a line of its own.
    """

    _JOINED = re.compile(r'(?<=[^\s])(?=(?:WARNING|WANRING|ERROR|FATAL)\b)')

    def __init__(self) -> None:
        self.fd = -1
        self._pos = 0

    def capture(self, ops: ModuleType) -> None:
        if self.fd >= 0:
            return
        try:
            fd, path = tempfile.mkstemp(prefix=f'rlt-opensees-{os.getpid()}-', suffix='.log')
        except OSError:  # no temporary folder: OpenSees' output stays on stderr
            return
        try:
            ops.logFile(path, '-noEcho')
        except Exception:  # an OpenSees without logFile: its output stays on stderr
            os.close(fd)
            return
        finally:
            # OpenSees holds the file open and this process reads it through its own descriptor: the name goes
            # at once, so that no log is left in the temporary folder by a process that is killed (no atexit runs)
            with contextlib.suppress(OSError):
                os.unlink(path)
        self.fd = fd

    def take(self) -> list[str]:
        """The lines OpenSees wrote since the last call (empty lines dropped)."""
        if self.fd < 0:
            return []
        chunks = []
        try:
            while chunk := os.pread(self.fd, 1 << 16, self._pos):
                chunks.append(chunk)
                self._pos += len(chunk)
        except OSError:
            return []
        text = self._JOINED.sub('\n', b''.join(chunks).decode('utf-8', errors='replace'))
        return [line.rstrip() for line in text.splitlines() if line.strip()]


#: The capture of this process (OpenSees holds one log file per process).
OUTPUT = OpenSeesOutput()


class CommandFailed(Exception):
    """A command of ``build`` that raised.

    Args:
        command: The call as the user wrote it (:func:`call_text`).
        error: What OpenSees (or Python) raised.
    """

    def __init__(self, command: str, error: BaseException) -> None:
        super().__init__(command)
        self.command = command
        self.error = error


def call_text(name: str, args: tuple[Any, ...]) -> str:
    """An ``ops`` command as the user wrote it (``ops.name(args)``), its arguments cut to 60 characters."""
    text = ', '.join(repr(a) for a in args)
    return f'ops.{name}({text if len(text) <= 60 else text[:57] + "..."})'


class TracedOps:
    """The ``ops`` module as ``build`` sees it: every command goes through to OpenSees; the analysis
    commands are noted (with what ``analyze`` returned), and a command that raises is named."""

    def __init__(self, ops: ModuleType) -> None:
        self._ops = ops
        self.calls: list[tuple[str, tuple[Any, ...], Any]] = []

    def __getattr__(self, name: str) -> Any:
        attr = getattr(self._ops, name)
        if not callable(attr):
            return attr

        def command(*args: Any, **kwargs: Any) -> Any:
            try:
                result = attr(*args, **kwargs)
            except Exception as exc:  # OpenSeesError, or a wrong argument type
                raise CommandFailed(call_text(name, args), exc) from exc
            if name in ANALYSIS_COMMANDS:
                self.calls.append((name, args, result))
            return result
        return command


def load_build(path: Path) -> Any:
    """The ``build`` function of the user's model file, the file run as Python runs a script.

    Raises:
        ConfigError: If the file is missing or a folder, cannot be run, or defines no ``build(ops)``.
    """
    src = str(path)
    if not path.is_file():
        raise ConfigError(src, '', 'is a folder, not an OpenSees model file' if path.is_dir() else
                          'OpenSees model file not found')
    import sys
    # As Python runs a script: its folder on the path, so that it (and its build) imports its own helpers.
    folder = str(path.resolve().parent)
    if folder not in sys.path:
        sys.path.insert(0, folder)
    try:
        namespace = runpy.run_path(src)
    except Exception as exc:  # the user's file: any error there is reported as one line
        raise ConfigError(src, '', f'cannot be run ({type(exc).__name__}: {exc})') from exc
    build = namespace.get('build')
    if not callable(build):
        raise ConfigError(src, 'build', 'the model file defines no build(ops) function')
    return build


def error_text(exc: BaseException) -> str:
    """An OpenSees error's text, without its pointer to the log ("See stderr output")."""
    text = str(exc).strip()
    if not text or text.lower().startswith(('see stderr', 'see log')):
        return f"{type(exc).__name__}; OpenSees' output is in the log"
    return f'{type(exc).__name__}: {text}'
