"""Parameter campaigns: many co-simulations of one system with varied parameters, on dask.

``cosim sweep SPEC.toml --out DIR [--workers N | --scheduler ADDRESS] [--resume]``

A campaign spec (TOML) names the system, the fixed settings and the varied ones::

    [campaign]
    name = "quick"
    seed = 7                 # root of the numpy SeedSequence of the random draws
    samples = 4              # random draws per grid point (default 1)
    stop_time = 2.0          # s
    step = 1e-3              # communication step h (s)
    ss_start = 0.5           # steady-state window start (default: 25 % of stop_time)
    paired = true            # draw j is the same at every grid point (common random numbers)
    draw_sampling = "random" # or "lhs": the samples as a Latin hypercube (one per stratum)
    timeout_s = 600          # wall-time limit of one run (optional)

    [system]
    paper_loop = true        # the paper's loop: Controller, Arm (TwoLinkArm), Reference
    controller = "IT2AFSTC"  # the controller FMU (IT2AFSTC | FSTC | FSMC | any <name>.fmu)
    fmu_dir = "dist"         # where the FMUs are (relative to the spec file or the cwd)
    # ssp = "system.ssp"     # ... or any SSP 1.0 system instead of the paper loop

    [fixed]                  # "Component.variable" = value (parameters or start values)
    "Arm.coriolis_paper" = true

    [grid]                   # varied on a grid: cartesian product (or mode = "zip")
    mode = "cartesian"
    controller = ["IT2AFSTC", "FSTC", "FSMC"]          # paper loop only
    "Reference.omega[1]" = {linspace = [0.5, 2.0, 4]}  # also logspace = [lo, hi, n]

    [random]                 # random draws, one value per run
    "Arm.q0[1]" = {dist = "uniform", low = -1.5708, high = 1.5708}
    "Arm.d_freq" = {dist = "normal", mean = 2.0, std = 0.3}
    dist_scale = {dist = "loguniform", low = 0.5, high = 3.0}   # auxiliary: no component

    [derived]                # computed from auxiliary names (arithmetic and math functions)
    "Arm.d_amp[1]" = "0.6 * dist_scale"

    [metrics]                # defaults for the paper loop shown
    error = ["Controller.e[1]", "Controller.e[2]"]
    control = ["Controller.u[1]", "Controller.u[2]"]
    state = ["Arm.q[1]", "Arm.q[2]"]
    sampled = ["Controller"]  # sampled-data components: their outputs shift one row back
    bound = 0.5               # bounded: max |e_i| over the last 75 % of the horizon below this
    diverge = 100.0           # diverged: a state beyond this (or non-finite)

Runs are numbered grid-major: run ``g * samples + j`` is grid point ``g``, draw ``j``.  Each
run's random values come from its own child of ``SeedSequence(seed)`` (child ``j`` when
``paired``, else child ``run_id``), drawn in declaration order, so the table does not depend on
the worker count or on the order in which runs finish.  Every value (fixed, grid, drawn or
derived) is checked before the first run: the variable must exist and be settable, lie within
the modelDescription's min/max, and pass physical sanity rules (masses, lengths and the
integrator sub-step > 0, ``m_i - |dm_i| > 0`` under mass variation, universe radii > 0).

Execution: a dask.distributed ``LocalCluster`` (``--workers``, default the core count, one
thread per worker, BLAS/OpenMP threads 1) or an existing cluster (``--scheduler``).  Workers
share no filesystem with the client: the FMU files travel as bytes inside a worker plugin,
each worker writes them once into its local directory, and each task carries only the run's
parameters and returns one row of scalars.  Results stream back with ``as_completed``.

Failure isolation: every dask worker runs its co-simulations in one long-lived child process
(:mod:`cosim.campaign.child`) that keeps its
``Master`` objects (FMUs extracted and loaded once).  When an FMU segfaults or aborts, only
that child dies: the task that was running in it becomes a ``failed`` row naming the signal,
and the next task starts a fresh child.  This was chosen over dask's ``allowed-failures`` and
``KilledWorker`` because with task queuing a dying worker also holds tasks that never ran,
which would be blamed (or retried and killed again) with it; a child per worker blames
exactly the run that crashed, never restarts the worker, keeps the FMUs on the worker and adds
only a pipe round trip per run.  A worker that dies anyway (out of memory) still becomes a
``failed`` row: ``allowed-failures`` is set to 1 on a local cluster and ``KilledWorker`` is
caught.

Results in ``DIR``: ``results.csv`` (appended as runs finish, rewritten sorted by run id at the
end), ``results.npz`` (or ``results.parquet`` with pyarrow), ``campaign.json`` (spec hash,
counts, throughput), ``logs/`` (stderr of crashed runs), ``report.md`` and figures.  An
interrupted campaign continues with ``--resume`` from the rows already written; it refuses
when the spec's hash differs from the one recorded.

Modules: :mod:`~cosim.campaign.spec` (spec parsing and expansion), :mod:`~cosim.campaign.values`
(system and value validation), :mod:`~cosim.campaign.execute` (dask plugin, task and client),
:mod:`~cosim.campaign.child` (the crash-isolating child and its pipe protocol),
:mod:`~cosim.campaign.table` (the result table's IO), :mod:`~cosim.campaign.report` (robustness
table and figures), :mod:`~cosim.campaign.commands` (``cosim sweep``).
"""
