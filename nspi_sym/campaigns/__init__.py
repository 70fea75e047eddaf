"""Scenarios, trials and campaigns: running controllers many times and reporting on them.

Along a campaign's data path, each module depending only on those listed before it:

* :mod:`.scenario`: :class:`~.scenario.Scenario`, named parameterised set-ups (the paper's
  live in ``examples/scenarios/``, installed as :mod:`nspi_sym.scenarios`);
* :mod:`.sampling_options`: the MPPI baseline's scenario parameters and runner;
* :mod:`.json_output`, :mod:`.progress`, :mod:`.provenance`: JSON cleaning, progress bars,
  software versions and machine;
* :mod:`.trial`: one trial (build, simulate, return its arrays): what a worker runs;
* :mod:`.presets`: named parameter sets of a scenario (``paper``, ``recommended``, files);
* :mod:`.spec`: what a campaign computes, its key and its trial seeds;
* :mod:`.storage`: the directory layout, atomic writes, trial files and manifests;
* :mod:`.summary`: metrics of a trial, summaries of many, the table;
* :mod:`.plots`, :mod:`.report`, :mod:`.animate`: figures, report.md/report.html, GIFs;
* :mod:`.executors`: this process, local worker processes or a Dask cluster;
* :mod:`.engine`: :func:`~.engine.run_campaign`, scheduling, resume, outputs.

May import the core, :mod:`nspi_sym.codegen`, :mod:`nspi_sym.controllers` and the scenario
registry; never the CLI (:mod:`nspi_sym.commands`). Nothing is imported eagerly here, so a
scenario module importing :mod:`.scenario` does not load matplotlib.
"""
