"""Robustness campaigns: many flights of a scenario with varied values, flown on Dask.

``quadmrac campaign SPEC.toml --out DIR`` (docs/campaign.md). :mod:`.spec` reads and checks
the spec and gives each flight its seed and values, :mod:`.run` flies the batches on Dask and
keeps the Parquet parts and ``campaign.json``, :mod:`.summary` writes ``summary.html``.
``quadmrac bench SUITE --out DIR`` (docs/bench.md): :mod:`.suite` reads a suite of named
conditions and gives its paired flights, :mod:`.bench` flies them, :mod:`.bench_page` writes
``bench.json`` and ``bench.html``. :mod:`.engine` is what both share (the Dask cluster, the
loops compiled, the output folder's state and lock, signals).
Needs the ``campaign`` extra (``pip install 'quadmrac[campaign]'``: dask[distributed], pyarrow).
``SpecError`` and ``load_spec`` are imported on first use (so that importing :mod:`.engine`
to start the workers' server costs nothing).
"""

__all__ = ["SpecError", "load_spec"]


def __getattr__(name):
    if name in __all__:
        from . import spec

        return getattr(spec, name)
    raise AttributeError(f"module 'quadmrac.campaign' has no attribute {name!r}")
