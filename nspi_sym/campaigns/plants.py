"""The plant of a trial: the design model, or a scenario's physics engine, seen through the loop.

A scenario declares the plants it supports besides the design model (``Scenario.plants``:
name -> factory(setup) -> :class:`~nspi_sym.plant.Plant`) and the state groups whose
measurement noise can be set; every scenario has ``plant``, ``plant.delay``,
``plant.saturation`` and ``plant.noise.<group>`` (see
:func:`~nspi_sym.campaigns.scenario.plant_parameters`). With the design plant and no
disturbance a trial runs :func:`nspi_sym.simulate`'s own closed loop, the numbers of every
earlier release; otherwise the plant is wrapped in :class:`~nspi_sym.plant.Disturbed`, its noise
seeded from the trial's seed (a stream of its own, independent of the controllers').
``controller.delay_compensation`` puts the controller's predictor over ``plant.delay`` periods
in the loop (:class:`~nspi_sym.plant.Predicted`): the controller then acts on the design
model's prediction of the state its input will meet.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..plant import DesignPlant, Disturbed, Plant, Predicted

PLANT_STREAM = 0x706C616E74  # "plant": the noise stream's key next to the trial seed


def disturbances(setup) -> dict:
    """The ``Disturbed`` options ``setup``'s values ask for (empty when none)."""
    values = setup.values or {}
    out: dict = {}
    noise = {g: values[f"plant.noise.{g}"] for g in setup.noise_groups if values.get(f"plant.noise.{g}", 0) > 0}
    if noise:
        out["noise"] = noise
    if values.get("plant.delay", 0):
        out["delay"] = int(values["plant.delay"])
    if values.get("plant.saturation", 0):
        s = float(values["plant.saturation"])
        out["saturation"] = (-s, s)
    return out


def trial_plant(setup, seed: int | None) -> Plant | None:
    """The plant a trial of ``setup`` with ``seed`` runs on; None: simulate's own design model."""
    kind, extra = (setup.values or {}).get("plant", "design"), disturbances(setup)
    if kind == "design" and not extra:
        return None
    if kind == "design":
        base: Plant = DesignPlant(setup.hierarchy.system, setup.method)
    elif kind in setup.plants:
        base = setup.plants[kind](setup)
    else:
        raise ConfigError(f"plant={kind!r}: this scenario runs on {['design', *setup.plants]}")
    if not extra:
        return base
    stream = np.random.SeedSequence([0 if seed is None else int(seed), PLANT_STREAM])
    plant: Plant = Disturbed(base, seed=stream, **extra)
    if (setup.values or {}).get("controller.delay_compensation") and extra.get("delay"):
        plant = Predicted(plant, extra["delay"], setup.dt, method=setup.method)
    return plant


def describe_plant(setup) -> dict:
    """What the trials' plant is, for the campaign record: its identity (built once, closed)."""
    plant = trial_plant(setup, 0)
    if plant is None:
        return {"kind": "design", "method": setup.method}
    try:
        return plant.identity()
    finally:
        plant.close()
