"""The physics floor: a system's blocks stepped in a plain Python loop, no FMI.

:class:`PlainLoop` instantiates the FMU scripts' own block classes (``fmus/controller.py``,
``fmus/quadrotor.py``, ..., whichever scripts the system's FMUs were built from, through
``orchestrator.fmubuild.FMU_NAMES``) directly in this process, takes them through their FMI
initialization in Python (``setup_experiment``, ``enter_initialization_mode``, the
scenario's parameters and start values through ``set_real``/``set_integer``,
``exit_initialization_mode``: none of it timed), and then steps them with the blocks'
hooks only:

- per master step, for each instance in the master's Gauss-Seidel stepping order
  (``orchestrator.plan_schedule``): copy its connected inputs from the source
  blocks' output attributes (plain attribute assignments), set ``time = t``, call its
  ``step(t, h)`` hook, set ``time = t + h`` and, for a direct-feedthrough block, call its
  ``compute_outputs()`` hook (what the master's getReal after the doStep triggers); an
  instance with a step multiplier m > 1 (multi-rate, ``Instance.multiplier``) only at the
  master steps that end on its grid, over [t + h - m h, t + h], as the master steps it;
- at the start time (and, where the schedule needs it, at every communication point), the
  propagation through the feedthrough blocks as the master does it (inputs copied,
  ``compute_outputs()``).

So the floor runs exactly the arithmetic the FMUs run, with the same integrators and sub-steps
(the blocks' own ``step``: the Controller's law and its RK4 with held inputs, the
Quadrotor's RK4, the Trajectory's Rabinovich-Fabrikant advance and desired signals, and in
the practical chain the Saturation, ActuatorLag, Wind and Sensor blocks), and whatever
makes those blocks cheaper makes the floor cheaper. It leaves out everything between the
master and the hooks: FMI and ctypes, pythonfmu's C wrapper and its list conversions, the
FMU base class's per-call work (``do_step``'s saved outputs and finiteness check, the
getters' lazy refresh), the master's loop and the recording. Because the calls and their
order are the master's, the floor's final state equals a Gauss-Seidel co-simulation's
bit for bit (``tests/test_benchmarks.py`` checks it).
"""
from __future__ import annotations

import importlib.util
import sys
import time as _time
from pathlib import Path

_classes: dict[Path, type] = {}


def _load_support_modules() -> None:
    """Load the FMU support modules under the names the block scripts import them by.

    The scripts say ``from fmu_support import QuadFmuSlave`` (which does ``from fmu_block
    import ...``) and ``from quadmodel... import``; the builder renames the first two inside
    an FMU. Here they are loaded from their files (``orchestrator.fmubuild.BLOCK_FILE``,
    ``SUPPORT_FILE``) into ``sys.modules`` as ``fmu_block`` and ``fmu_support``, once; a
    module already there under that name is used if it is the same file. ``quadmodel`` is
    an installed package.
    """
    from orchestrator.fmubuild import BLOCK_FILE, SUPPORT_FILE

    for name, path in ((BLOCK_FILE.stem, BLOCK_FILE), (SUPPORT_FILE.stem, SUPPORT_FILE)):
        loaded = sys.modules.get(name)
        if loaded is not None:
            if Path(getattr(loaded, "__file__", "") or "").resolve() != path.resolve():
                raise RuntimeError(f"a module {name!r} from {getattr(loaded, '__file__', None)} is already imported; "
                                   f"the physics floor needs the one of {path}")
            continue
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[name]
            raise


def block_class(model_identifier: str) -> type:
    """The block class of the FMU script that builds ``model_identifier``.

    The script (``orchestrator.fmubuild.FMU_NAMES``) is imported once, as a module of its
    own, after the support modules it imports (``_load_support_modules``).

    Parameters
    ----------
    model_identifier : str
        The FMU's model identifier, e.g. ``"Controller"``.

    Returns
    -------
    type
        The class of that name in the script.

    Raises
    ------
    ValueError
        If no FMU script builds it, or the script has no class of that name.
    RuntimeError
        If another module is already imported as ``fmu_block`` or ``fmu_support``.
    """
    from orchestrator.fmubuild import FMU_NAMES

    script = FMU_NAMES.get(model_identifier)
    if script is None:
        raise ValueError(f"no FMU script builds {model_identifier!r} (orchestrator.fmubuild.FMU_NAMES has "
                         f"{', '.join(FMU_NAMES)})")
    if script not in _classes:
        _load_support_modules()
        spec = importlib.util.spec_from_file_location(f"_benchmark_block_{model_identifier}", script)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        cls = getattr(module, model_identifier, None)
        if cls is None:
            raise ValueError(f"{script} defines no class {model_identifier}")
        _classes[script] = cls
    return _classes[script]


class PlainLoop:
    """The blocks of ``system``, initialized, ready to ``run``: the physics floor.

    Each instance's block class is instantiated in this process, given its start values and
    parameters, initialized, and stepped in the master's Gauss-Seidel order (with its
    propagation order and step multipliers), without FMI.

    Parameters
    ----------
    system : orchestrator.system.System
        A validated system of the project's FMUs.

    Attributes
    ----------
    blocks : dict
        ``{instance: block object}``.
    step_order : list of str
        The instances in stepping order.

    Raises
    ------
    RuntimeError
        If a block's initialization fails.
    """

    def __init__(self, system):
        from orchestrator import plan_schedule

        self.system = system
        exp = system.experiment
        self.t0, self.h = exp.start_time, exp.step
        self.k = 0
        self.blocks = {}
        for name, inst in system.instances.items():
            cls = block_class(inst.model_description.coSimulation.modelIdentifier)
            block = cls(instance_name=name)
            block.setup_experiment(exp.start_time, exp.stop_time, None)
            block.enter_initialization_mode()
            values = {**inst.start_values, **inst.parameters}
            for variable_name, value in values.items():
                variable = inst.variables[variable_name]
                if variable.type == "Real":
                    block.set_real([variable.value_reference], [float(value)])
                else:
                    block.set_integer([variable.value_reference], [int(value)])
            block.exit_initialization_mode()
            failure = getattr(block, "_failure", None)
            if failure:
                raise RuntimeError(f"{name}: initialization failed: {failure}")
            self.blocks[name] = block
        schedule = plan_schedule(system, "gauss-seidel")
        self.step_order = list(schedule.step_order)
        # per instance: (block, its __dict__, [(source __dict__, output name, input name)], feedthrough,
        # step multiplier)
        self._plan = {}
        for name, inst in system.instances.items():
            pairs = [(self.blocks[c.source].__dict__, c.source_variable, c.target_variable)
                     for c in system.connections if c.target == name]
            block = self.blocks[name]
            self._plan[name] = (block, block.__dict__, pairs, bool(block.DIRECT_FEEDTHROUGH),
                                int(getattr(inst, "multiplier", 1)))
        self._propagation = [self._plan[name] for name in schedule.propagation_order] \
            * max(1, schedule.propagation_passes)
        self._propagate_each_step = bool(schedule.propagate_each_step)
        self._propagate()

    def _propagate(self) -> None:
        for block, d, pairs, _, _ in self._propagation:
            for source, output, input_name in pairs:
                d[input_name] = source[output]
            block.compute_outputs()

    @property
    def t(self) -> float:
        """The current communication point [s]."""
        return self.t0 + self.k * self.h

    def run(self, n_steps: int) -> float:
        """Advance ``n_steps`` master steps.

        Parameters
        ----------
        n_steps : int
            Master steps.

        Returns
        -------
        float
            The wall time taken [s].
        """
        plan = [self._plan[name] for name in self.step_order]
        t0, h, k = self.t0, self.h, self.k
        propagate = self._propagate if self._propagate_each_step else None
        wall0 = _time.perf_counter()
        for k in range(k, k + n_steps):
            if propagate is not None and k > 0:
                propagate()
            t = t0 + k * h
            t_next = t0 + (k + 1) * h
            for block, d, pairs, feedthrough, m in plan:
                if m == 1:
                    ts, hs = t, h
                elif (k + 1) % m:
                    continue
                else:
                    ts, hs = t0 + (k + 1 - m) * h, m * h
                for source, output, input_name in pairs:
                    d[input_name] = source[output]
                block.time = ts
                block.step(ts, hs)
                block.time = t_next
                if feedthrough:
                    block.compute_outputs()
        wall = _time.perf_counter() - wall0
        self.k += n_steps
        return wall

    def run_timed(self, n_steps: int) -> dict[str, float]:
        """As ``run``, with every block's calls timed.

        The timers add a little to each block; the figures are for the shares, not the total.

        Parameters
        ----------
        n_steps : int
            Master steps.

        Returns
        -------
        dict of str to float
            ``{instance: wall time [s] in its step and compute_outputs}``.
        """
        plan = [(name, *self._plan[name]) for name in self.step_order]
        spent = dict.fromkeys(self.blocks, 0.0)
        clock, t0, h = _time.perf_counter, self.t0, self.h
        for k in range(self.k, self.k + n_steps):
            if self._propagate_each_step and k > 0:
                self._propagate()           # not attributed to the blocks
            t, t_next = t0 + k * h, t0 + (k + 1) * h
            for name, block, d, pairs, feedthrough, m in plan:
                if m == 1:
                    ts, hs = t, h
                elif (k + 1) % m:
                    continue
                else:
                    ts, hs = t0 + (k + 1 - m) * h, m * h
                for source, output, input_name in pairs:
                    d[input_name] = source[output]
                start = clock()
                block.time = ts
                block.step(ts, hs)
                block.time = t_next
                if feedthrough:
                    block.compute_outputs()
                spent[name] += clock() - start
        self.k += n_steps
        return spent

    def value(self, column: str) -> float:
        """The current value of an output.

        Parameters
        ----------
        column : str
            ``"<instance>.<variable>"``.

        Returns
        -------
        float
        """
        instance, variable = column.split(".", 1)
        return self.blocks[instance].__dict__[variable]


def measure(system, sim_time: float) -> dict:
    """The plain loop over ``sim_time`` (after setup), and the blocks' times from a second, instrumented flight of the same length.

    Parameters
    ----------
    system : orchestrator.system.System
        A validated system of the project's FMUs.
    sim_time : float
        Simulated time [s] (rounded to whole master steps, at least one).

    Returns
    -------
    dict
        ``{"simulated_s", "wall_s", "blocks": {instance: s}}``.
    """
    loop = PlainLoop(system)
    n = max(1, round(sim_time / loop.h))
    wall = loop.run(n)
    blocks = PlainLoop(system).run_timed(n)
    return {"simulated_s": n * loop.h, "wall_s": wall, "blocks": blocks}
