"""Robustness campaigns (``bike campaign``): sweeps and Monte Carlo over the in-process loop.

One concept per module, none imports rclpy:

* :mod:`.spec` parses and validates a campaign YAML (:class:`CampaignSpec`, :class:`SpecError`);
* :mod:`.plants` maps a plant name to how :func:`bike_sim.batch.simulate` is called;
* :mod:`.tracks` builds the generated tracks (S-curve, hairpin) and loads the others;
* :mod:`.cases` expands a spec into cases (grid x Monte Carlo draws) with stable ids;
* :mod:`.runner` runs one case and returns its result row (the only module that calls the
  simulation);
* :mod:`.backends` runs cases on a local process pool or a Dask cluster;
* :mod:`.store` keeps one file per finished case (resume, lost workers) and writes the
  tables (Parquet, CSV) and ``summary.json``;
* :mod:`.report` draws the heatmaps and writes ``report.md``;
* :mod:`.cli` is the ``bike campaign`` command.

See docs/campaigns.md.
"""
