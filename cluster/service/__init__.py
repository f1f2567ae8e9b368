"""MPI glue of the service: commands from the host, the worker loop.

::

    rank 0 (cluster/host)             ranks 1..P (worker_rank.py)
      command --Ibcast (2 steps)-->     wait with Test + sleep (no spinning)
                                        palettes, render brick, compose (workers' comm)
      gather  <----- final pieces ---   gather over COMM_WORLD
      reports <----- isend ---------    per-rank stage times, or the error

Only small dicts travel as commands (the validated view and style, never
invalid state); pixels only move in compositing and the final gather.

The host sees its workers only through ``workers.py`` (the ``Workers``
interface): ``mpi_workers.py`` is the MPI side of the arrows above,
``synthetic.py`` an in-process stand-in (no MPI, no GL) and ``local.py`` the
real host loop on a real socket with it, for tests and page development.
``assemble.py`` puts ``npr-cluster serve`` together on every rank.

``job.py`` and ``launch.py`` are the other side: running the whole service
(or any child) from outside, in its own process group under a hard deadline
(``Job``, ``ServiceJob``), for the launcher, the benchmarks and the tests.
"""
