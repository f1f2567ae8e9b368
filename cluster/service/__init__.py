"""MPI glue of the service: commands from the host, the worker loop.

::

    rank 0 (cluster/host)             ranks 1..P (worker.py)
      command --Ibcast (2 steps)-->     wait with Test + sleep (no spinning)
                                        palettes, render brick, compose (workers' comm)
      gather  <----- final pieces ---   gather over COMM_WORLD
      reports <----- isend ---------    per-rank stage times, or the error

Only small dicts travel as commands (the validated view and style, never
invalid state); pixels only move in compositing and the final gather.

``job.py`` is the other side: running the whole service (or any child) from
outside, in its own process group under a hard deadline (``Job``,
``ServiceJob``), for the launcher, the benchmarks and the tests.
"""
