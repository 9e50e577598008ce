"""One process-wide FMI 2 logger callback.

fmpy's native logger proxy (``fmpy.logging.addLoggerProxy``, which formats the printf-style
messages that ctypes cannot) keeps ONE process-wide pointer to the Python logger registered
last, and every FMU of the process logs through it, whatever callbacks it was instantiated
with. A logger that is garbage-collected while still registered crashes the next FMU that
logs (a segmentation fault). So the process has exactly one callbacks struct, created here,
alive until exit, and registered again before each use (another library may have registered
its own since). Messages are routed to handlers by instance name.

FMI 3.0 (``fmi3LogMessageCallback``): the message is a plain string, so no proxy is needed,
and pythonfmu3 keeps the callback per instance (in its ``Component``), not process-wide. But
the callback gets the ``instanceEnvironment`` the importer passed to
``fmi3InstantiateCoSimulation`` instead of the instance name, and it must stay alive as
long as any instance that may call it (one left unfreed after fmi3Fatal too). So there is
again one process-wide callback object (``LOG_MESSAGE_3``), never collected, and each
instance gets an environment token (``environment``) that routes its messages to its
instance name; fmpy's ``FMU3Slave.instantiate`` (which passes a NULL environment and keeps
the callback only on the FMU object) is not used.
"""
from __future__ import annotations

import logging
from ctypes import byref
from typing import Callable

from fmpy import calloc, free
from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE)
from fmpy.fmi3 import fmi3LogMessageCallback

log = logging.getLogger(__name__)

Handler = Callable[[str, int, str, str], None]   # (instance name, status, category, message)
_handlers: dict[str, list[Handler]] = {}


def _route(name: str, status: int, category, message) -> None:
    text = message.decode("utf-8", "replace") if message else ""
    cat = category.decode("utf-8", "replace") if category else ""
    stack = _handlers.get(name)
    if stack:
        stack[-1](name, status, cat, text)
    else:
        log.log(logging.DEBUG if status == 0 else logging.WARNING, "%s [%d]: %s", name, status, text)


def _dispatch(environment, instance_name, status, category, message) -> None:
    # called from C: must never raise
    try:
        _route(instance_name.decode("utf-8", "replace") if instance_name else "?", status, category, message)
    except Exception:  # noqa: BLE001 - an exception here would unwind through C
        pass


def _dispatch3(environment, status, category, message) -> None:
    # FMI 3.0 logMessage, called from C: must never raise
    try:
        _route(_environments.get(environment or 0, "?"), status, category, message)
    except Exception:  # noqa: BLE001 - an exception here would unwind through C
        pass


CALLBACKS = fmi2CallbackFunctions()
CALLBACKS.logger = fmi2CallbackLoggerTYPE(_dispatch)
CALLBACKS.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
CALLBACKS.freeMemory = fmi2CallbackFreeMemoryTYPE(free)


LOG_MESSAGE_3 = fmi3LogMessageCallback(_dispatch3)
_environments: dict[int, str] = {}     # FMI 3.0 instanceEnvironment token -> instance name
_next_token = 1


def environment(instance_name: str) -> int:
    """A new FMI 3.0 instanceEnvironment token for ``instance_name``.

    Pass it with ``LOG_MESSAGE_3`` to fmi3InstantiateCoSimulation, and ``release_environment`` it
    once the instance is freed.

    Parameters
    ----------
    instance_name : str
        The instance whose messages the token routes.

    Returns
    -------
    int
        The token.
    """
    global _next_token
    token = _next_token
    _next_token += 1
    _environments[token] = instance_name
    return token


def release_environment(token: int | None) -> None:
    """Forget an ``environment`` token (a late message of its instance is then logged as from '?').

    Parameters
    ----------
    token : int or None
        The token (None: nothing to forget).
    """
    if token is not None:
        _environments.pop(token, None)


def callbacks():
    """The process-wide callbacks struct, (re)registered with fmpy's proxy; pass it to instantiate().

    Returns
    -------
    fmpy.fmi2.fmi2CallbackFunctions
        The one struct of the process.
    """
    try:
        from fmpy.logging import addLoggerProxy
        addLoggerProxy(byref(CALLBACKS))
    except Exception as exc:  # noqa: BLE001 - messages then arrive unformatted, still readable
        log.debug("fmpy logger proxy unavailable: %s", exc)
    return CALLBACKS


def add_handler(instance_name: str, handler: Handler) -> None:
    """Route the log messages of ``instance_name`` to ``handler`` (the latest added wins).

    Parameters
    ----------
    instance_name : str
        The instance.
    handler : callable
        ``handler(instance_name, status, category, message)``; called from C, it must not raise.
    """
    _handlers.setdefault(instance_name, []).append(handler)


def remove_handler(instance_name: str, handler: Handler) -> None:
    """Undo ``add_handler``.

    Parameters
    ----------
    instance_name : str
        The instance.
    handler : callable
        The handler added for it.
    """
    stack = _handlers.get(instance_name, [])
    if handler in stack:
        stack.remove(handler)
    if not stack:
        _handlers.pop(instance_name, None)
