"""What happened when a run stopped early: the breakdown condition and a one-paragraph report.

A run stops early when an FMU call returns fmi2Discard, fmi2Error or fmi2Fatal; the master
then writes the results recorded so far with ``metrics["failure"]`` (instance, call,
time_s, status, fmu_message, condition; see ``master.run``). The condition is the short name
of the violated condition, e.g. ``"mu1 <= 0"`` where the control law is singular (mu1 =
m xi_13 must stay positive, eq. (32) of the paper) or ``"tilt beyond 1.5 rad"`` where B(eta)
and W(eta) are singular. The project's FMUs report it explicitly: the FMI log category of their
error message carries it (``fmus/fmu_block.py``, ``fmi.slaves.condition_of_category``), and nothing
here parses it out of the message. This module turns that into:

* ``condition_of(failure)``: the condition of a failure, the reported one, else (an FMU that
  reports none, e.g. one built by another tool) ``failure_condition(fmu_message)``, a text
  fallback: the first clause of the FMU's message;
* ``breakdown(metrics)``: ``{"time_s", "instance", "condition"}`` of a failed run, None for a
  completed one (used by the Monte-Carlo statistics and the robustness map);
* ``describe_failure(results, ...)``: the paragraph the CLI prints: which instance, which
  call and status, which condition, when, the last finite values of the flight (position,
  desired position, attitude, mu1, commanded and applied forces) and where the partial
  results are.
"""
from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..results.store import results_file
from ..core.status import RunStatus

# "<instance>: step failed at t = <time> s: " (fmu_support) is repeated by the report itself
_PREFIX = re.compile(r"^\s*[\w.]+: (?:step|computing outputs|[\w ]+) failed at t = [-+0-9.eE]+ s: ")


def failure_reason(message: str) -> str:
    """The FMU's message without its "<instance>: step failed at t = ... s: " prefix.

    Parameters
    ----------
    message : str
        The FMU's message (``metrics["failure"]["fmu_message"]``; messages joined by " | ").

    Returns
    -------
    str
        The first message, without the prefix.
    """
    first = (message or "").split(" | ")[0].strip()
    return _PREFIX.sub("", first) or first


def failure_condition(message: str) -> str:
    """The text fallback for an FMU that reports no condition: its message's first clause.

    Only for FMUs that do not carry the condition in the log category of their error message
    (FMUs built by other tools, or an error without a known condition); the project's FMUs
    carry it, and ``condition_of`` takes that.

    Parameters
    ----------
    message : str
        The FMU's message.

    Returns
    -------
    str
        The reason (``failure_reason``) up to its first colon, at most 80 characters;
        ``"unknown"`` for an empty message.
    """
    reason = failure_reason(message)
    return reason.split(":")[0].strip()[:80] or "unknown"


def condition_of(failure: Mapping[str, Any]) -> str | None:
    """The violated condition of a failure: the one the FMU reported, else the text fallback.

    Parameters
    ----------
    failure : mapping
        ``metrics["failure"]`` of a failed run (``condition``, ``fmu_message``).

    Returns
    -------
    str or None
        ``failure["condition"]`` when the FMU reported one; otherwise
        ``failure_condition(fmu_message)``; None when there is neither (no message).
    """
    condition = failure.get("condition")
    if condition:
        return str(condition)
    message = failure.get("fmu_message") or ""
    return failure_condition(message) if message else None


def breakdown(metrics: Mapping[str, Any]) -> dict | None:
    """Where and why a run stopped on an FMU failure.

    Parameters
    ----------
    metrics : mapping
        The run's metrics (metrics.json).

    Returns
    -------
    dict or None
        ``{"time_s", "instance", "condition"}`` (``condition_of``; ``"unknown"`` if the FMU said
        nothing) of a failed run, None for any other.
    """
    failure = metrics.get("failure")
    if metrics.get("status") != RunStatus.FAILED or not isinstance(failure, Mapping):
        return None
    return {"time_s": failure.get("time_s"), "instance": failure.get("instance"),
            "condition": condition_of(failure) or "unknown"}


def _vector(values) -> str:
    return "(" + ", ".join(f"{v:.4g}" for v in values) + ")"


def _last(results, columns: list[str]) -> np.ndarray | None:
    if not all(c in results for c in columns):
        return None
    return np.array([results[c][-1] for c in columns], float)


def _flight_values(results) -> list[str]:
    """Phrases with the last recorded values of the quantities a flight engineer looks at."""
    parts = []
    p = _last(results, [f"plant.{a}" for a in "xyz"])
    p_d = _last(results, [f"trajectory.{a}_d" for a in "xyz"])
    if p is not None:
        text = f"position p = {_vector(p)} m"
        if p_d is not None:
            text += f" (desired {_vector(p_d)} m, ||p~|| = {np.linalg.norm(p_d - p):.3g} m)"
        parts.append(text)
    eta = _last(results, [f"plant.{a}" for a in ("phi", "theta", "psi")])
    if eta is not None:
        parts.append(f"attitude (phi, theta, psi) = {_vector(eta)} rad")
    mu1 = _last(results, ["controller.mu1"])
    if mu1 is not None:
        parts.append(f"mu1 = {mu1[0]:.4g} N")
    forces = _last(results, [f"controller.f{k}" for k in range(1, 5)])
    if forces is not None:
        history = np.column_stack([results[f"controller.f{k}"] for k in range(1, 5)])
        finite = history[np.isfinite(history)]
        peak = f" (largest magnitude so far {np.abs(finite).max():.3g} N)" if finite.size else ""
        parts.append(f"commanded forces f1..f4 = {_vector(forces)} N{peak}")
    for instance in ("wind", "lag", "saturation"):
        applied = _last(results, [f"{instance}.f{k}" for k in range(1, 5)])
        if applied is not None:
            parts.append(f"forces reaching the plant ({instance}) = {_vector(applied)} N")
            break
    return parts


def describe_failure(results, *, scenario: str | None = None, out_dir: str | Path | None = None,
                     figures: list | None = None) -> str:
    """One paragraph on a run that stopped early: what failed, where, when, the last values.

    Parameters
    ----------
    results : Results
        The Results of the failed run (``SimulationError.results``): ``.time``, ``.columns``,
        ``[column]``, ``.metrics`` with ``"failure"`` (and ``"stop_time_s"``).
    scenario : str, optional
        Name for the first words (default: ``metrics["scenario"]``).
    out_dir : str or pathlib.Path, optional
        Folder the partial results were written to.
    figures : list, optional
        The figure files drawn (named in the paragraph if any).

    Returns
    -------
    str
        The paragraph.
    """
    metrics = results.metrics
    failure = metrics.get("failure") or {}
    name = scenario or metrics.get("scenario") or "the run"
    instance = failure.get("instance", "?")
    t_fail = failure.get("time_s")
    stop = metrics.get("stop_time_s")
    message = failure.get("fmu_message") or ""
    reason = failure_reason(message) or "the FMU logged no message"
    condition = condition_of(failure)
    when = f"at t = {t_fail:.6g} s" if isinstance(t_fail, (int, float)) else "during initialization"
    of = f" of {stop:g} s" if isinstance(stop, (int, float)) and isinstance(t_fail, (int, float)) else ""
    sentences = [f"{name}: simulation stopped {when}{of}: instance '{instance}' returned"
                 f" {failure.get('status', '?')} from {failure.get('call', '?')}"
                 + (" (in the master step starting at that time)" if failure.get("call") == "fmi2DoStep" else "")
                 + f" because {reason}"
                 + (f" [condition: {condition}]." if condition and condition != reason else ".")]
    if failure.get("status") == "non-finite":     # orchestrator.master.nonfinite: the producer's output
        consumer = failure.get("consumer")
        sentences = [f"{name}: simulation stopped {when}{of}: {instance}.{failure.get('variable', '?')} is "
                     f"{failure.get('value', '?')} (a non-finite output of '{instance}')"
                     + (f", and {consumer}" if consumer else "") + "."]
    n = len(results.time)
    if n:
        t_last = float(results.time[-1])
        values = _flight_values(results)
        if not values:      # not a quadrotor loop: the failing instance's own outputs
            own = [c for c in results.columns if c.startswith(f"{instance}.")][:6]
            values = [f"{c} = {results[c][-1]:.6g}" for c in own]
        if values:
            sentences.append(f"Last recorded values, at t = {t_last:.6g} s: " + "; ".join(values) + ".")
        bad = [c for c in results.columns if not np.all(np.isfinite(results[c]))]
        finite = ("every recorded value is finite" if not bad else
                  f"{len(bad)} columns hold non-finite values ({', '.join(bad[:5])}{', ...' if len(bad) > 5 else ''})")
        where = f" to {out_dir}/" if out_dir is not None else ""
        written = results_file(out_dir) if out_dir is not None else None
        files = f"{written.name if written else 'results.csv'}, metrics.json" + (", figures/" if figures else "")
        sentences.append(f"The results up to t = {t_last:.6g} s ({n} samples; {finite}) are written{where}"
                         f" ({files}).")
    else:
        sentences.append("Nothing was recorded before the failure.")
    return " ".join(sentences)


def finite_or_none(value) -> float | None:
    """``value`` as a float if it is a finite number, else None.

    Parameters
    ----------
    value : object
        Anything (a metric read from metrics.json).

    Returns
    -------
    float or None
        The number, or None for a non-finite number, a bool or a non-number.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if math.isfinite(value) else None
