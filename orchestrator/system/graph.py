"""The graph algorithms of a system: algebraic loops and the calling order (``plan_schedule``).

Algebraic loops: ``feedthrough_graph`` links output o_A to output o_B when o_A feeds an
input of B on which o_B depends directly (FMI ModelStructure); a cycle of it is an
algebraic loop (``find_algebraic_loops``, found with Tarjan's strongly connected
components, ``strongly_connected_components``).

Calling order (``plan_schedule``): which instance is stepped when, and how feedthrough is resolved.

From the outputs' declared dependencies on inputs (FMI ModelStructure): an instance is
*feedthrough* if any of its outputs depends directly on an input, and an output is
*consistent at t* when it has the value the coupled system has at t.

Propagation at a communication point t_k: the feedthrough instances, in dependency order,
each get their inputs set from the current outputs and then have their outputs read, so
after it every output is consistent at t_k (the system has no algebraic loop; an
instance-level cycle without a variable-level one takes more than one pass, and the number
of passes is computed beforehand).

Stepping order of the sequential algorithms (Gauss-Seidel, predictor-corrector): the
strongly connected components of the connection graph in dependency order (a component
feeding another one goes first); inside a component (a feedback loop), first the instances
without feedthrough, then the feedthrough ones in dependency order, ties by declaration
order. That cuts every feedback loop at the input of a block without feedthrough, the only
place where a one-step delay is unavoidable (see ``orchestrator.master.algorithms``). Jacobi steps
in declaration order.

Above the model layer; below the loader. The master (``orchestrator.master.runner``) and the
master algorithms (``orchestrator.master.algorithms``) use ``plan_schedule``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping

from .model import Connection, Instance, System

__all__ = ["feedthrough_graph", "strongly_connected_components", "find_algebraic_loops", "describe_loop",
           "Schedule", "plan_schedule"]


def feedthrough_graph(instances: Mapping[str, Instance], connections: Iterable[Connection]):
    """The directed graph over outputs whose cycles are the algebraic loops.

    Parameters
    ----------
    instances : mapping of str to Instance
        The instances by name (every connection's target among them).
    connections : iterable of Connection
        The connections.

    Returns
    -------
    dict
        ``(instance, output)`` -> the outputs ``(instance, output)`` it reaches directly: an
        edge o_A -> o_B when o_A feeds an input of B on which o_B depends directly.
    """
    consumers: dict[tuple[str, str], list[tuple[str, str]]] = {}
    for c in connections:
        target = instances[c.target]
        for out, deps in target.dependencies.items():
            if c.target_variable in deps:
                consumers.setdefault((c.source, c.source_variable), []).append((c.target, out))
    return consumers


def strongly_connected_components(nodes: list, successors: Mapping) -> list[list]:
    """The strongly connected components of a directed graph (Tarjan's algorithm, iterative).

    Parameters
    ----------
    nodes : list
        Every node, in the order they are visited.
    successors : mapping
        Node -> its successors (a node missing has none).

    Returns
    -------
    list of list
        The components, in reverse topological order (a component comes after every one it
        reaches).
    """
    index: dict = {}
    low: dict = {}
    on_stack: set = set()
    stack: list = []
    components: list[list] = []
    counter = 0
    for root in nodes:
        if root in index:
            continue
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        work = [(root, iter(successors.get(root, ())))]
        while work:
            node, succs = work[-1]
            advanced = False
            for succ in succs:
                if succ not in index:
                    index[succ] = low[succ] = counter
                    counter += 1
                    stack.append(succ)
                    on_stack.add(succ)
                    work.append((succ, iter(successors.get(succ, ()))))
                    advanced = True
                    break
                if succ in on_stack:
                    low[node] = min(low[node], index[succ])
            if advanced:
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                components.append(component)
    return components


def find_algebraic_loops(instances: Mapping[str, Instance],
                         connections: Iterable[Connection]) -> list[list[tuple[str, str]]]:
    """Every algebraic loop of a system.

    Parameters
    ----------
    instances : mapping of str to Instance
        The instances by name (every connection's source and target among them).
    connections : iterable of Connection
        The connections.

    Returns
    -------
    list of list of tuple of (str, str)
        One shortest cycle per strongly connected component of ``feedthrough_graph``, as
        its outputs ``(instance, output)``, starting at the first declared one.
    """
    graph = feedthrough_graph(instances, connections)
    nodes = [(i.name, o) for i in instances.values() for o in i.outputs]
    position = {node: n for n, node in enumerate(nodes)}
    loops = []
    for component in strongly_connected_components(nodes, graph):
        if len(component) == 1 and component[0] not in graph.get(component[0], ()):
            continue
        members = set(component)
        start = min(component, key=position.__getitem__)
        # breadth-first search for the shortest way back to start inside the component
        previous = {start: None}
        frontier = [start]
        last = None
        while frontier and last is None:
            next_frontier = []
            for node in frontier:
                successors = graph.get(node, ())
                if start in successors:
                    last = node
                    break
                for succ in successors:
                    if succ in members and succ not in previous:
                        previous[succ] = node
                        next_frontier.append(succ)
            frontier = next_frontier
        cycle = []
        node = last
        while node is not None:
            cycle.append(node)
            node = previous[node]
        loops.append(cycle[::-1])
    return loops


def describe_loop(cycle: list[tuple[str, str]]) -> str:
    """A loop in instance terms, for messages.

    Parameters
    ----------
    cycle : list of tuple of (str, str)
        The loop's outputs ``(instance, output)``, e.g. ``[("controller", "f1"), ("saturation", "f1")]``.

    Returns
    -------
    str
        The instances it passes, back to the first, e.g. ``"controller -> saturation -> controller"``.
    """
    names = [cycle[0][0]]
    for inst, _ in cycle[1:]:
        if inst != names[-1]:
            names.append(inst)
    if names[-1] != names[0] or len(names) == 1:
        names.append(names[0])
    return " -> ".join(names)



# --------------------------------------------------------------------------- calling order

@dataclass
class Schedule:
    """The calling order of a system (see the module docstring).

    Parameters
    ----------
    algorithm : str
        The master algorithm it is for.
    step_order : list of str
        The instances in stepping order.
    propagation_order : list of str
        The feedthrough instances in dependency order.
    propagation_passes : int
        Passes of ``propagation_order`` that make every output consistent.
    propagate_each_step : bool
        False: (Gauss-Seidel) the sweep already leaves every output consistent.
    read_after_step : list of str
        Jacobi: the instances whose outputs are read right after their doStep.
    """

    algorithm: str
    step_order: list[str]            # instances in stepping order
    propagation_order: list[str]     # feedthrough instances in dependency order
    propagation_passes: int          # passes of propagation_order to make every output consistent
    propagate_each_step: bool        # False: (Gauss-Seidel) the sweep already leaves all outputs consistent
    read_after_step: list[str]       # Jacobi: instances whose outputs are read right after doStep


def _ordered(nodes: list[str], edges: dict[str, set[str]], rank: dict[str, int]) -> list[str]:
    """Topological order of ``nodes`` (edges restricted to them), ties and cycles broken by rank."""
    members = set(nodes)
    indegree = {n: 0 for n in nodes}
    for n in nodes:
        for m in edges.get(n, ()):
            if m in members and m != n:
                indegree[m] += 1
    order, remaining = [], set(nodes)
    while remaining:
        ready = [n for n in remaining if indegree[n] == 0]
        node = min(ready or remaining, key=rank.__getitem__)   # no ready node: a cycle, cut it here
        order.append(node)
        remaining.discard(node)
        for m in edges.get(node, ()):
            if m in remaining and m != node:
                indegree[m] -= 1
    return order


def plan_schedule(system: System, algorithm: str | None = None) -> Schedule:
    """The stepping and propagation order of a system.

    Parameters
    ----------
    system : System
        A validated system (without algebraic loops).
    algorithm : str, optional
        One of ``ALGORITHMS`` (default: the experiment's).

    Returns
    -------
    Schedule
        The calling order.

    Raises
    ------
    RuntimeError
        If the propagation does not converge (an algebraic loop, which validation refuses).
    """
    algorithm = algorithm or system.experiment.algorithm
    instances = system.instances
    rank = {name: n for n, name in enumerate(instances)}
    edges: dict[str, set[str]] = {name: set() for name in instances}
    for c in system.connections:
        if c.source != c.target:
            edges[c.source].add(c.target)
    source = {(c.target, c.target_variable): (c.source, c.source_variable) for c in system.connections}
    feedthrough = [n for n in instances if instances[n].feedthrough]
    # the outputs that cross the FMI boundary: every Real one, and the non-Real ones that are connected
    typed_sources = {(c.source, c.source_variable) for c in system.connections
                     if instances[c.source].variables[c.source_variable].type != "Real"}
    outputs_of = {n: instances[n].real_outputs + [o for o in instances[n].outputs if (n, o) in typed_sources]
                  for n in instances}

    def outputs_valid_after(inst, valid) -> set:
        """Outputs of ``inst`` consistent after setting its inputs from ``valid`` sources."""
        result = set()
        for out in outputs_of[inst]:
            deps = instances[inst].dependencies[out]
            if all(source.get((inst, i)) in valid or (inst, i) not in source for i in deps):
                result.add((inst, out))
        return result

    all_outputs = {(n, o) for n in instances for o in outputs_of[n]}

    # propagation: repeat the pass until every output is consistent
    propagation_order = _ordered(feedthrough, edges, rank)
    valid = {(n, o) for n in instances for o in outputs_of[n] if not instances[n].dependencies[o]}
    passes = 0
    while valid != all_outputs and propagation_order:
        before = len(valid)
        for inst in propagation_order:
            valid |= outputs_valid_after(inst, valid)
        passes += 1
        if len(valid) == before:       # cannot happen without an algebraic loop (validated)
            raise RuntimeError("propagation does not converge: algebraic loop")
    if propagation_order and passes == 0:
        passes = 1

    if algorithm == "jacobi":
        step_order = list(instances)
        propagate_each_step = True
    else:
        components = strongly_connected_components(list(instances), edges)
        comp_of = {n: k for k, comp in enumerate(components) for n in comp}
        comp_edges: dict[int, set[int]] = {k: set() for k in range(len(components))}
        for a, targets in edges.items():
            for b in targets:
                if comp_of[a] != comp_of[b]:
                    comp_edges[comp_of[a]].add(comp_of[b])
        comp_rank = {k: min(rank[n] for n in comp) for k, comp in enumerate(components)}
        step_order = []
        for k in _ordered(list(range(len(components))), comp_edges, comp_rank):
            comp = sorted(components[k], key=rank.__getitem__)
            step_order += _ordered([n for n in comp if not instances[n].feedthrough], edges, rank)
            step_order += _ordered([n for n in comp if instances[n].feedthrough], edges, rank)
        swept: set = set()
        for inst in step_order:
            swept |= outputs_valid_after(inst, swept)
        propagate_each_step = swept != all_outputs
    read_after_step = [n for n in instances
                       if any(not instances[n].dependencies[o] for o in outputs_of[n])
                       or not instances[n].feedthrough]
    return Schedule(algorithm, step_order, propagation_order, passes, propagate_each_step, read_after_step)
