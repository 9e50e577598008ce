"""Calling order of a system: which instance is stepped when, and how feedthrough is resolved.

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
place where a one-step delay is unavoidable (see ``orchestrator.algorithms``). Jacobi steps
in declaration order.
"""
from __future__ import annotations

from dataclasses import dataclass

from .system import System, strongly_connected_components

@dataclass
class Schedule:
    """Calling order of a system (see the module docstring)."""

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
    """Stepping and propagation order of ``system`` for ``algorithm`` (default: the experiment's)."""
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

