"""The benchmark's results: medians of the samples, the ratios between them, the targets, the table.

``benchmarks/run.py`` measures; this module turns its samples into the result sections of the
JSON file (``aggregate``), computes every ratio between figures present (``ratios``) and the
issue 8 targets (``targets``), and prints the table (``report``). The systems, algorithms and
master step that name the figures are defined here, for both.
"""
from __future__ import annotations

import statistics

from benchmarks import bridging, peers

SCENARIOS = ("paper-ideal", "practical-nonoise-rf")
ALGORITHMS = ("gauss-seidel", "jacobi", "predictor-corrector")
STEP = 1e-3

#: issue 8's targets: (label, path of the measured figure, "min" or "max", target value)
TARGETS = (
    ("ideal loop, stepping, Gauss-Seidel [sim s / wall s]",
     ("speed", "paper-ideal", "gauss-seidel", "stepping", "sim_s_per_wall_s"), "min", 12.0),
    ("practical chain, stepping, Gauss-Seidel [sim s / wall s]",
     ("speed", "practical-nonoise-rf", "gauss-seidel", "stepping", "sim_s_per_wall_s"), "min", 8.0),
    ("ideal loop: physics floor / co-simulation", ("ratios", "paper-ideal gauss-seidel: floor / stepping"),
     "max", 1.5),
    ("practical chain: physics floor / co-simulation",
     ("ratios", "practical-nonoise-rf gauss-seidel: floor / stepping"), "max", 1.5),
    ("ideal loop: orchestrator / libcosim", ("ratios", "paper-ideal: orchestrator / libcosim"), "min", 3.0),
    ("ideal loop: orchestrator / ecos", ("ratios", "paper-ideal: orchestrator / ecos"), "min", 3.0),
    ("practical chain: orchestrator / libcosim", ("ratios", "practical-nonoise-rf: orchestrator / libcosim"),
     "min", 3.0),
    ("practical chain: orchestrator / ecos", ("ratios", "practical-nonoise-rf: orchestrator / ecos"), "min", 3.0),
    ("sweep parallel efficiency on 2 workers", ("ratios", "sweep: parallel efficiency t1 / (2 t2)"), "min", 0.85),
    ("ideal loop: predictor-corrector / Gauss-Seidel wall per step (issue 9)",
     ("ratios", "paper-ideal wall per step: predictor-corrector / gauss-seidel"), "max", 2.5),
    ("main job (300 s flight, figures) [wall s]", ("main_job", "wall_s"), "max", 40.0),
    # issue 20's
    ("trivial C FMUs, pinned: orchestrator (kernel) / ecos", ("ratios", "trivial: orchestrator kernel / ecos"),
     "min", 0.8),
    ("trivial C FMUs: orchestrator (kernel, recording on) us per instance per step",
     ("trivial", "orchestrator_kernel", "recording_on", "us_per_instance_step"), "max", 1.0),
    ("ideal loop, Gauss-Seidel: kernel / Python loop",
     ("ratios", "paper-ideal gauss-seidel: kernel / python loop"), "min", 1.0),
    ("practical chain, Gauss-Seidel: kernel / Python loop",
     ("ratios", "practical-nonoise-rf gauss-seidel: kernel / python loop"), "min", 1.0),
)

#: instances of the trivial-FMU section (benchmarks/trivial.py)
TRIVIAL_INSTANCES = 3



# --------------------------------------------------------------------------- aggregation

def _median(values: list[float]) -> float:
    return float(statistics.median(values))


def _speed(figures: list[dict], step: float = STEP) -> dict:
    speeds = [f["simulated_s"] / f["wall_s"] for f in figures]
    median = _median(speeds)
    return {"sim_s_per_wall_s": median, "us_per_master_step": 1e6 * step / median,
            "simulated_s": figures[0]["simulated_s"], "samples_sim_s_per_wall_s": speeds}


def _median_tree(figures: list[dict]) -> dict:
    """Median, field by field, of dicts of numbers (nested dicts alike); other values from the first."""
    first = figures[0]
    out = {}
    for key, value in first.items():
        if isinstance(value, dict):
            out[key] = _median_tree([f[key] for f in figures])
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            out[key] = _median([f[key] for f in figures])
        else:
            out[key] = value
    return out


def aggregate(samples: dict[tuple, list[dict]]) -> dict:
    """The result sections from the samples: medians over the rounds.

    Parameters
    ----------
    samples : dict of tuple to list of dict
        ``{key: [figures of each round]}`` (``run.measure_all``); the key's first part names the
        section (``"speed"``, ``"physics_floor"``, ``"bridging_floor"``, ``"breakdown"``,
        ``"peers"``, ``"sweep"``, ``"main_job"``), the rest the path inside it.

    Returns
    -------
    dict
        The nested result sections, each figure the median of its samples (speeds also as µs per
        master step; the breakdown also per master step).
    """
    out: dict = {}
    for key, figures in samples.items():
        section = key[0]
        if section in ("speed", "peers", "trivial"):
            value = _speed(figures)
            if section == "trivial":
                value["us_per_instance_step"] = value["us_per_master_step"] / TRIVIAL_INSTANCES
        elif section == "physics_floor":
            value = _speed(figures)
            steps = round(figures[0]["simulated_s"] / STEP)
            value["blocks_us_per_master_step"] = {
                name: 1e6 * _median([f["blocks"][name] for f in figures]) / steps for name in figures[0]["blocks"]}
        elif section == "bridging_floor":
            value = _median_tree(figures)
        elif section == "breakdown":
            value = _median_tree(figures)
            steps = value["master_steps"]
            for entry in value["instances"].values():
                entry["us_per_master_step"] = 1e6 * (entry["set_s"] + entry["do_step_s"] + entry["get_s"]) / steps
            value["master_us_per_master_step"] = 1e6 * value["master_s"] / steps
            value["total_us_per_master_step"] = 1e6 * value["total_s"] / steps
        elif section == "sweep":
            walls = [f["wall_s"] for f in figures]
            value = {"wall_s": _median(walls), "runs": figures[0]["runs"], "samples_wall_s": walls}
        else:
            value = _median_tree(figures)
        node = out
        for part in key[:-1]:
            node = node.setdefault(part, {})
        node[key[-1]] = value
    return out


def lookup(results: dict, path) -> float:
    """The number at ``path`` in the results.

    Parameters
    ----------
    results : dict
        The results (with ``"ratios"`` for a ratio's path).
    path : tuple
        A tuple of keys, or ``("ratios", name)`` for a ratio.

    Returns
    -------
    float

    Raises
    ------
    KeyError, StopIteration, TypeError
        When the figure is not there.
    """
    if path[0] == "ratios":
        return next(r["value"] for r in results["ratios"] if r["name"] == path[1])
    node = results
    for part in path:
        node = node[part]
    return node


def ratios(results: dict) -> list[dict]:
    """Every ratio between figures present in ``results``; a ratio whose figures are absent is left out.

    Parameters
    ----------
    results : dict
        The aggregated results.

    Returns
    -------
    list of dict
        ``{"name", "value", "numerator", "denominator", "scale"}`` each (numerator and
        denominator as key paths; value = scale * numerator / denominator).
    """
    found = []

    def add(name, numerator, denominator, scale=1.0):
        try:
            a, b = lookup(results, numerator), lookup(results, denominator)
        except (KeyError, StopIteration, TypeError):
            return
        found.append({"name": name, "value": scale * a / b, "numerator": list(numerator),
                      "denominator": list(denominator), "scale": scale})

    for s in SCENARIOS:
        for a in ALGORITHMS:
            add(f"{s} {a}: floor / stepping", ("physics_floor", s, "sim_s_per_wall_s"),
                ("speed", s, a, "stepping", "sim_s_per_wall_s"))
        for a in ALGORITHMS:
            add(f"{s} {a}: whole command / stepping", ("speed", s, a, "whole_command", "sim_s_per_wall_s"),
                ("speed", s, a, "stepping", "sim_s_per_wall_s"))
        add(f"{s} stepping: jacobi / gauss-seidel", ("speed", s, "jacobi", "stepping", "sim_s_per_wall_s"),
            ("speed", s, "gauss-seidel", "stepping", "sim_s_per_wall_s"))
        add(f"{s} wall per step: predictor-corrector / gauss-seidel",
            ("speed", s, "gauss-seidel", "stepping", "sim_s_per_wall_s"),
            ("speed", s, "predictor-corrector", "stepping", "sim_s_per_wall_s"))
        for tool in peers.TOOLS:
            add(f"{s}: orchestrator / {tool}", ("speed", s, "jacobi", "stepping", "sim_s_per_wall_s"),
                ("peers", s, tool, "sim_s_per_wall_s"))
        add(f"{s}: master's share of the stepping", ("breakdown", s, "master_s"), ("breakdown", s, "total_s"))
        for a in ALGORITHMS:
            add(f"{s} {a}: kernel / python loop", ("speed", s, a, "stepping", "sim_s_per_wall_s"),
                ("speed", s, a, "stepping_python", "sim_s_per_wall_s"))
    found += trivial_ratios(results)
    add("bridging: doStep, quadfmu / pythonfmu", ("bridging_floor", "quadfmu", "do_step_us"),
        ("bridging_floor", "pythonfmu", "do_step_us"))
    add("sweep: parallel efficiency t1 / (2 t2)", ("sweep", "workers_1", "wall_s"),
        ("sweep", "workers_2", "wall_s"), 0.5)
    return found


def trivial_ratios(results: dict) -> list[dict]:
    """The ratios of the trivial-FMU section (``benchmarks/trivial.py``), as ``ratios`` gives them.

    Parameters
    ----------
    results : dict
        The aggregated results.

    Returns
    -------
    list of dict
        ``{"name", "value", "numerator", "denominator", "scale"}`` each, for the figures present.
    """
    found = []
    speed = ("sim_s_per_wall_s",)
    pairs = [("trivial: orchestrator kernel / python loop, recording off", ("orchestrator_kernel", "recording_off"),
              ("orchestrator_python", "recording_off")),
             ("trivial: orchestrator kernel / python loop, recording on", ("orchestrator_kernel", "recording_on"),
              ("orchestrator_python", "recording_on")),
             ("trivial: orchestrator kernel, recording on / off", ("orchestrator_kernel", "recording_on"),
              ("orchestrator_kernel", "recording_off"))]
    pairs += [(f"trivial: orchestrator kernel / {tool}", ("orchestrator_kernel", "recording_off"),
               (tool, "recording_off")) for tool in peers.TOOLS]
    pairs += [(f"trivial: orchestrator kernel / {tool}, recording on", ("orchestrator_kernel", "recording_on"),
               (tool, "recording_on")) for tool in peers.TOOLS]
    pairs += [(f"trivial: orchestrator python loop / {tool}", ("orchestrator_python", "recording_off"),
               (tool, "recording_off")) for tool in peers.TOOLS]
    for name, numerator, denominator in pairs:
        try:
            a = lookup(results, ("trivial",) + numerator + speed)
            b = lookup(results, ("trivial",) + denominator + speed)
        except (KeyError, StopIteration, TypeError):
            continue
        found.append({"name": name, "value": a / b, "numerator": ["trivial", *numerator, *speed],
                      "denominator": ["trivial", *denominator, *speed], "scale": 1.0})
    return found


def targets(results: dict) -> list[dict]:
    """The issue 8 targets (``TARGETS``) whose figure is present, measured.

    Parameters
    ----------
    results : dict
        The aggregated results, with their ``"ratios"``.

    Returns
    -------
    list of dict
        ``{"figure", "target", "measured", "met"}`` each.
    """
    out = []
    for label, path, sense, target in TARGETS:
        try:
            value = lookup(results, path)
        except (KeyError, StopIteration, TypeError):
            continue
        met = value >= target if sense == "min" else value <= target
        out.append({"figure": label, "target": f"{'>=' if sense == 'min' else '<='} {target:g}",
                    "measured": value, "met": bool(met)})
    return out


# --------------------------------------------------------------------------- report

def _fmt(value: float) -> str:
    return f"{value:.4g}"


def report(results: dict) -> str:
    """The printed table: machine, settings and every section present, the ratios, the targets and the notes.

    Parameters
    ----------
    results : dict
        The complete results (``machine``, ``settings``, the sections, ``ratios``, ``targets``,
        ``notes``).

    Returns
    -------
    str
    """
    lines = []
    m = results["machine"]
    st = results["settings"]
    lines.append(f"machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, fmpy {m['fmpy']}, "
                 f"pythonfmu {m['pythonfmu']}, {m['date']}, load {m['load_average_1min']}, commit {m['commit']}")
    lines.append(f"settings: {st['sim_time_s']:g} s flights at a {st['step_s']:g} s step, sweep flights "
                 f"{st['sweep_flight_s']:g} s, median of {st['repeats']} interleaved round(s)")
    if "speed" in results or "physics_floor" in results:
        lines += ["", "simulated s per wall s (us per master step); stepping: the kernel where it covers the run",
                  f"  {'system':<22}{'algorithm':<21}{'stepping':>20}{'Python loop':>20}{'whole command':>22}"]
        for section, label in (("speed", ""),):
            for s in SCENARIOS:
                for a in ALGORITHMS:
                    row = results.get(section, {}).get(s, {}).get(a)
                    if not row:
                        continue
                    cells = []
                    for kind in ("stepping", "stepping_python", "whole_command"):
                        f = row.get(kind)
                        cells.append(f"{_fmt(f['sim_s_per_wall_s'])} ({f['us_per_master_step']:.0f} us)" if f else "-")
                    lines.append(f"  {s + label:<22}{a:<21}{cells[0]:>20}{cells[1]:>20}{cells[2]:>22}")
        for s in SCENARIOS:
            f = results.get("physics_floor", {}).get(s)
            if f:
                cell = f"{_fmt(f['sim_s_per_wall_s'])} ({f['us_per_master_step']:.0f} us)"
                lines.append(f"  {s:<22}{'physics floor':<14}{cell:>20}")
    if "bridging_floor" in results:
        lines += ["", "bridging floor, us per call (master's ctypes call path, minimal FMU)",
                  f"  {'FMU':<12}{'doStep':>9}" + "".join(f"{'set(' + n + ')':>10}" for n in map(str, bridging.COUNTS))
                  + "".join(f"{'get(' + n + ')':>10}" for n in map(str, bridging.COUNTS)) + f"{'master step':>13}"]
        for kind, f in results["bridging_floor"].items():
            lines.append(f"  {kind:<12}{f['do_step_us']:>9.2f}"
                         + "".join(f"{f['set_real_us'][str(n)]:>10.2f}" for n in bridging.COUNTS)
                         + "".join(f"{f['get_real_us'][str(n)]:>10.2f}" for n in bridging.COUNTS)
                         + f"{f['master_step_us']:>13.2f}")
    for s, b in results.get("breakdown", {}).items():
        floor_blocks = results.get("physics_floor", {}).get(s, {}).get("blocks_us_per_master_step", {})
        lines += ["", f"breakdown {s}, Gauss-Seidel, us per master step ({b['source']}; "
                      "floor: the same block in the physics floor)",
                  f"  {'instance':<14}{'set':>9}{'doStep':>9}{'get':>9}{'total':>9}{'share':>8}{'floor':>9}"]
        steps, total = b["master_steps"], b["total_s"]
        for name, e in b["instances"].items():
            in_floor = f"{floor_blocks[name]:>9.1f}" if name in floor_blocks else ""
            lines.append(f"  {name:<14}{1e6 * e['set_s'] / steps:>9.1f}{1e6 * e['do_step_s'] / steps:>9.1f}"
                         f"{1e6 * e['get_s'] / steps:>9.1f}{e['us_per_master_step']:>9.1f}"
                         f"{100 * e['us_per_master_step'] * 1e-6 * steps / total:>7.1f}%{in_floor}")
        lines.append(f"  {'master':<14}{'':>27}{b['master_us_per_master_step']:>9.1f}"
                     f"{100 * b['master_s'] / total:>7.1f}%")
        lines.append(f"  {'total':<14}{'':>27}{b['total_us_per_master_step']:>9.1f}")
    if "peers" in results:
        lines += ["", "peers stepping the exported SSP alone, simulated s per wall s"]
        for s, tools in results["peers"].items():
            for tool, f in tools.items():
                lines.append(f"  {s:<22}{tool:<14}{_fmt(f['sim_s_per_wall_s']):>10}")
    if "trivial" in results:
        lines += ["", f"trivial C FMUs ({TRIVIAL_INSTANCES} Van der Pol, no connections, pinned to one core), "
                      "simulated s per wall s (us per master step, per instance)"]
        for who, rows in results["trivial"].items():
            for recording, f in rows.items():
                lines.append(f"  {who:<22}{recording:<15}{_fmt(f['sim_s_per_wall_s']):>10} "
                             f"({f['us_per_master_step']:.2f} us, {f['us_per_instance_step']:.2f} us)")
    if "sweep" in results:
        sw = results["sweep"]
        lines += ["", f"sweep of {sw['workers_1']['runs']} runs of {sw['flight_s']:g} s, wall s"]
        for w in (1, 2):
            lines.append(f"  {w} worker(s){_fmt(sw[f'workers_{w}']['wall_s']):>14}")
    if "main_job" in results:
        mj = results["main_job"]
        lines += ["", f"main job (python -m orchestrator run paper-ideal, {mj['simulated_s']:g} s, "
                      f"{mj['figures']:g} figures): "
                      f"{_fmt(mj['wall_s'])} s wall, {_fmt(mj['stepping_wall_s'])} s stepping"]
    if results["ratios"]:
        lines += ["", "ratios (of the medians above)"]
        width = max(len(r["name"]) for r in results["ratios"]) + 2
        for r in results["ratios"]:
            lines.append(f"  {r['name']:<{width}}{_fmt(r['value']):>10}")
    if results["targets"]:
        lines += ["", "targets (issues 8 and 20)"]
        width = max(len(t["figure"]) for t in results["targets"]) + 2
        for t in results["targets"]:
            lines.append(f"  {t['figure']:<{width}}{t['target']:>9}{_fmt(t['measured']):>10}  "
                         f"{'met' if t['met'] else 'not met'}")
    if results["notes"]:
        lines += ["", "notes"] + [f"  {n}" for n in results["notes"]]
    return "\n".join(lines)
