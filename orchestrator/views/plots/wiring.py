"""What a run's figures learn from the run itself: its force chain, saturation limits and hover force.

A run's metrics.json records its connections (``"connections"``, ``"a.f1 -> b.f1_in"``), the
FMU of every instance (``"instances"``, ``{name: model identifier}``) and the parameters its
scenario and ``--set`` gave (``"parameters"``). From them:

- ``force_chain``: the instances the rotor force ``f1`` passes through on its way into the
  plant, followed backwards from ``plant.f1`` along the connections, each with the label of
  its FMU's role (``ROLE_LABELS``); the last one is also "plant input". A block the run
  bypasses is not in the chain (a variant whose lag feeds the plant gets no "with wind").
- ``saturation_limits``: ``f_min``, ``f_max`` of the Saturation instance in the chain (the
  values the run set, else the FMU's defaults); None without one.
- ``hover_force``: ``m g / 4`` of the plant's parameters.

A run folder without these keys (written before they existed) gets the shipped Fig. 8 chain.
"""
from __future__ import annotations

import json
from pathlib import Path

from quadmodel.parameters import PLANT as PLANT_TABLE, SATURATION, defaults

from ...core.names import PLANT

__all__ = ["ROLE_LABELS", "read_metrics", "force_chain", "saturation_limits", "hover_force", "force_options"]

#: the label of a force stage by the model identifier of its FMU
ROLE_LABELS = {"Controller": "commanded (controller)", "Saturation": "saturated", "ActuatorLag": "actuator (lag)",
               "Wind": "with wind", "Quadrotor": "plant input"}


def read_metrics(folder) -> dict:
    """The metrics.json of a run folder, or ``{}`` when absent or unreadable.

    Parameters
    ----------
    folder : str or os.PathLike
        The run folder.

    Returns
    -------
    dict
        The metrics.
    """
    try:
        data = json.loads((Path(folder) / "metrics.json").read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _sources(connections) -> dict[str, str]:
    """{"target.input": "source.output"} of connection strings."""
    found = {}
    for text in connections:
        source, _, target = str(text).partition("->")
        if target:
            found[target.strip()] = source.strip()
    return found


def force_chain(metrics: dict, plant: str = PLANT) -> list[tuple[str, str]] | None:
    """The stages of the rotor force ``f1`` into the plant, first to last, with their labels.

    Parameters
    ----------
    metrics : dict
        A run's metrics.json (``connections`` and ``instances``).
    plant : str, optional
        The plant's instance name (default ``"plant"``).

    Returns
    -------
    list of (str, str) or None
        ``[(instance, label), ...]`` from the first block (the controller) to the one feeding the
        plant, whose label says "plant input"; ``[(plant, "plant input")]`` when no block feeds
        the plant's forces. None when metrics.json does not record the connections.
    """
    connections = metrics.get("connections")
    if not isinstance(connections, list):
        return None
    instances = metrics.get("instances") or {}
    sources = _sources(connections)
    chain: list[str] = []
    port = f"{plant}.f1"
    seen = set()
    while port in sources and port not in seen:
        seen.add(port)
        source = sources[port]
        instance = source.rpartition(".")[0]
        chain.insert(0, instance)
        port = next((f"{instance}.{name}" for name in ("f1_in", "f1")
                     if f"{instance}.{name}" in sources and f"{instance}.{name}" != source), "")
    stages = []
    for k, instance in enumerate(chain):
        label = ROLE_LABELS.get(str(instances.get(instance, "")), instance)
        if k == len(chain) - 1:
            label = f"{label[:-1]}, plant input)" if label.endswith(")") else f"{label} (plant input)"
        stages.append((instance, label))
    return stages or [(plant, "plant input")]


def _value(metrics: dict, instance: str, name: str, table: dict) -> float:
    value = (metrics.get("parameters") or {}).get(f"{instance}.{name}")
    return float(value) if isinstance(value, (int, float)) else float(defaults(table)[name])


def saturation_limits(metrics: dict, chain: list[tuple[str, str]]) -> tuple[float, float] | None:
    """``(f_min, f_max)`` of the Saturation instance in the chain.

    Parameters
    ----------
    metrics : dict
        The run's metrics.json (``instances``, ``parameters``).
    chain : list of (str, str)
        ``force_chain``'s stages.

    Returns
    -------
    tuple of float or None
        The limits, N: the values the run set, else the Saturation FMU's defaults; None when no
        Saturation is in the chain.
    """
    instances = metrics.get("instances") or {}
    for instance, _ in chain:
        if instances.get(instance) == "Saturation":
            return _value(metrics, instance, "f_min", SATURATION), _value(metrics, instance, "f_max", SATURATION)
    return None


def hover_force(metrics: dict, plant: str = PLANT) -> float:
    """``m g / 4`` of the plant's parameters (set, else the defaults), N.

    Parameters
    ----------
    metrics : dict
        The run's metrics.json (``parameters``).
    plant : str, optional
        The plant's instance name.

    Returns
    -------
    float
        The hover force per rotor, N.
    """
    return _value(metrics, plant, "m", PLANT_TABLE) * _value(metrics, plant, "g", PLANT_TABLE) / 4.0


def force_options(metrics: dict, res) -> dict:
    """The keyword options of the force figures from a run's own wiring and parameters.

    Parameters
    ----------
    metrics : dict
        The run's metrics.json.
    res : Results
        Its recording (a stage whose four forces are not recorded is left out).

    Returns
    -------
    dict
        ``{builder name: {option: value}}`` for ``figure_thrust_torques`` (``stages``, ``hover``),
        ``figure_rotor_forces`` and ``figure_rotor_forces_zoom`` (``stages``, ``f_min``, ``f_max``,
        ``hover``); ``{}`` for a run folder without connections in its metrics.json.
    """
    stages = force_chain(metrics)
    if stages is None:
        return {}
    stages = [(i, label) for i, label in stages if all(f"{i}.f{k}" in res for k in range(1, 5))]
    limits = saturation_limits(metrics, stages) or (None, None)
    hover = hover_force(metrics)
    forces = dict(stages=stages, f_min=limits[0], f_max=limits[1], hover=hover)
    return {"figure_thrust_torques": dict(stages=stages, hover=hover), "figure_rotor_forces": forces,
            "figure_rotor_forces_zoom": forces}
