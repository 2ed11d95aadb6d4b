"""`mjxplan quickstart`: the main job end to end, small, on the default family, on the CPU.

Each step is the library call a notebook would make; the outputs land in one
folder so a new user can look at every artefact.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np


def quickstart(out: str | Path = "mjxplan-quickstart", envs: int = 6, states: int = 4096, seed: int = 0) -> dict:
    from rich.console import Console

    from .render import render_grid
    from .scenes import make_family
    from .validity import Checker

    console = Console()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict = {"out": str(out)}

    console.rule("[bold]1. scenes: the default family (cleaning_robot)")
    family = make_family("cleaning_robot")
    scenes = [family.sample(seed + i) for i in range(envs)]
    for sc in scenes:
        console.print(f"  {sc.name}: {len(sc.active_obstacles)} obstacles, {sc.space.kind} space")

    console.rule("[bold]2. batched validity checks")
    rng = np.random.default_rng(seed)
    free, t0 = [], time.perf_counter()
    for sc in scenes:
        checker = Checker(sc)
        free.append(float(checker.valid(sc.space.sample(rng, states)).mean()))
    dt = time.perf_counter() - t0
    console.print(f"  {envs * states} states in {dt:.2f} s ({envs * states / dt:,.0f} states/s incl. compile); "
                  f"free fraction {np.mean(free):.2f}")
    summary["free_fraction"] = free

    console.rule("[bold]3. picture")
    pic = render_grid(scenes, out / "scenes.png")
    console.print(f"  wrote {pic}")
    summary["picture"] = str(pic)
    return summary
