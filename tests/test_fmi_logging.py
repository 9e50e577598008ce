"""orchestrator.fmi.fmu_log: the rules by which FMU log messages reach handlers, driven through the
process-wide C callbacks themselves (as an FMU calls them)."""
import logging

import pytest

from orchestrator.fmi import fmu_log as fmi_logging


def fmi2_log(instance, status, category, message):
    """What an FMI 2.0 FMU does: call the logger of the callbacks struct it was given."""
    fmi_logging.callbacks().logger(None, instance, status, category, message)


def fmi3_log(token, status, category, message):
    fmi_logging.LOG_MESSAGE_3(token, status, category, message)


@pytest.fixture
def collect():
    """handler factory: collect("name") -> (handler, list of its (instance, status, category, text));
    every handler added through it is removed at the end."""
    added = []

    def make(name):
        seen = []

        def handler(*args):
            seen.append(args)
        fmi_logging.add_handler(name, handler)
        added.append((name, handler))
        return handler, seen
    yield make
    for name, handler in added:
        fmi_logging.remove_handler(name, handler)


def test_messages_go_to_the_handler_of_their_instance(collect):
    _, a = collect("log-a")
    _, b = collect("log-b")
    fmi2_log(b"log-a", 0, b"logAll", b"hello a")
    fmi2_log(b"log-b", 3, b"logStatusError", b"bad b")
    assert a == [("log-a", 0, "logAll", "hello a")]
    assert b == [("log-b", 3, "logStatusError", "bad b")]


def test_the_latest_handler_wins_and_removing_it_restores_the_previous(collect):
    first, seen_first = collect("log-stack")
    second, seen_second = collect("log-stack")
    fmi2_log(b"log-stack", 0, b"c", b"one")
    fmi_logging.remove_handler("log-stack", second)
    fmi2_log(b"log-stack", 0, b"c", b"two")
    assert [m[3] for m in seen_second] == ["one"] and [m[3] for m in seen_first] == ["two"]
    fmi_logging.remove_handler("log-stack", second)        # removing twice is harmless
    fmi_logging.remove_handler("log-unknown", first)       # and so is removing from another name
    fmi2_log(b"log-stack", 0, b"c", b"three")
    assert [m[3] for m in seen_first] == ["two", "three"]


def test_without_a_handler_messages_go_to_the_python_log(caplog):
    with caplog.at_level(logging.DEBUG, logger="orchestrator.fmi.fmu_log"):
        fmi2_log(b"log-nobody", 0, b"c", b"just info")
        fmi2_log(b"log-nobody", 2, b"c", b"a discard")
    levels = [(r.levelno, r.getMessage()) for r in caplog.records if r.name == "orchestrator.fmi.fmu_log"]
    assert levels == [(logging.DEBUG, "log-nobody [0]: just info"), (logging.WARNING, "log-nobody [2]: a discard")]


def test_undecodable_or_missing_text_and_a_raising_handler_do_not_escape(collect):
    _, seen = collect("log-odd")
    fmi2_log(b"log-odd", 1, None, b"caf\xe9")
    fmi2_log(b"log-odd", 1, b"c", None)
    assert seen == [("log-odd", 1, "", "caf\ufffd"), ("log-odd", 1, "c", "")]

    def broken(*args):
        raise RuntimeError("handler bug")
    fmi_logging.add_handler("log-odd", broken)
    try:
        fmi2_log(b"log-odd", 0, b"c", b"still fine")        # the dispatcher swallows the exception
    finally:
        fmi_logging.remove_handler("log-odd", broken)
    fmi2_log(b"log-odd", 0, b"c", b"after")
    assert seen[-1] == ("log-odd", 0, "c", "after")


def test_fmi3_messages_are_routed_by_environment_token(collect, caplog):
    _, seen = collect("log-three")
    token = fmi_logging.environment("log-three")
    other = fmi_logging.environment("log-three")
    assert token != other
    fmi3_log(token, 0, b"logEvents", b"from three")
    fmi_logging.release_environment(token)
    fmi_logging.release_environment(None)
    with caplog.at_level(logging.WARNING, logger="orchestrator.fmi.fmu_log"):
        fmi3_log(token, 3, b"logEvents", b"late")             # a released token: logged as from '?'
    fmi3_log(other, 0, b"c", b"still routed")
    fmi_logging.release_environment(other)
    assert seen == [("log-three", 0, "logEvents", "from three"), ("log-three", 0, "c", "still routed")]
    assert "? [3]: late" in [r.getMessage() for r in caplog.records]
