"""A study's tasks: each point of the grid x a group of controllers x a chunk of seeds.

The controllers of a group fly in one stack (``montecarlo.simulate_together``: the paper's controllers
that share an objective share one search), so a task holds several cells (point, controller) over the
same seeds. Each seed's numbers equal ``simulate`` of that seed whatever the chunk or the group.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from uavtrack_core.controller_registry import PAPER_CONTROLLERS

#: seeds per task at most when the chunk is auto. A larger stack costs less per seed (the search's numpy calls
#: are shared: 1,000 seeds x 900 steps x the five paper controllers took 30% more CPU in chunks of 500 than of
#: 1,000; 200 seeds in chunks of 100, 30% more than of 200), and keeps more in memory (1,000 seeds x 3
#: controllers x 901 steps: about 0.7 GB of records) and in flight (an interrupted study loses those tasks)
MAX_AUTO_CHUNK = 1000
#: relative cost of a group's controllers, for the order of submission (the longest tasks first)
COST_ORDER = {"osa-rh": -1, "osa-global": 0, "mem-global": 1, "osa": 2, "mem": 3, "none": 4}


@dataclass(frozen=True)
class Task:
    """What one worker flies: a point's scenario (its full flat parameters, so a worker needs no file), a group
    of controllers, a chunk of seeds and steps, and the shadows evaluated on ``shadow_seeds``."""

    key: str                 # the task's name in the study directory: p<point>-g<group>-c<chunk>
    point: int
    parameters: dict
    controllers: tuple
    seeds: tuple
    steps: int
    shadows: dict
    shadow_seeds: tuple


def task_groups(controllers) -> list:
    """The controllers flown in one stack: the paper's (``controller_registry.PAPER_CONTROLLERS``) that
    share an objective (their search is one, ``controllers.choose_blocks``), in the order given, with
    none (no search) in the last of them (of the paper's, mem+mem-global is the cheaper: no B^-1 on
    the grid); every other controller (osa-rh, a user's) alone."""
    groups: dict = {}
    for name in controllers:
        builtin = name in PAPER_CONTROLLERS and name != "none"
        groups.setdefault(name.split("-")[0] if builtin else ("alone", name), []).append(name)
    out = list(groups.values())
    if "none" in controllers:
        searched = [g for g in out if g[0] in PAPER_CONTROLLERS and g != ["none"]]
        if searched:
            out.remove(["none"])
            searched[-1].insert(0, "none")
    return out


def auto_chunk(seeds: int, stacks: int, workers: int) -> int:
    """Seeds per task: as few chunks of each (point, group) stack as give every worker a task (a larger stack
    costs less per seed, an idle worker costs more), at most :data:`MAX_AUTO_CHUNK`."""
    chunks = math.ceil(max(1, workers) / max(1, stacks))
    return max(1, min(MAX_AUTO_CHUNK, math.ceil(seeds / chunks)))


def plan_tasks(spec, chunk: int) -> list:
    """Every task of ``spec`` in ``chunk``-seed chunks, in submission order: shadowed tasks first, then by
    the group's cost (``COST_ORDER``) and size, then point and seed."""
    groups = task_groups(spec.controllers)
    shadowed = set(spec.shadow_seeds)
    tasks = []
    for point in spec.points:
        for g, group in enumerate(groups):
            for c, first in enumerate(range(0, len(spec.seeds), chunk)):
                seeds = spec.seeds[first:first + chunk]
                shadows = {n: spec.shadows[n] for n in group if n in spec.shadows} if shadowed & set(seeds) else {}
                tasks.append(Task(f"p{point.index:04d}-g{g:02d}-c{c:05d}", point.index, point.scenario.parameters,
                                  tuple(group), tuple(seeds), spec.steps, shadows,
                                  tuple(s for s in seeds if s in shadowed) if shadows else ()))
    tasks.sort(key=lambda t: (not t.shadows, min(COST_ORDER.get(c, -1) for c in t.controllers),
                              -len(t.controllers), t.point, t.seeds[0]))
    return tasks
