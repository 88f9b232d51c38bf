"""The native FMI 2.0 bridge: how the FMU's C binary runs a pythonfmu slave in a process of its own.

This package goes into the FMU, under a name that carries the hash of its sources
(``railride_bridge_<hash>``). It holds the bridge's C sources, which ``railride build-fmu``
compiles into the FMU's binaries, and its Python half: :mod:`.bridge` (one FMI instance of a
slave, every call checked) and :mod:`.server` (the loop that serves a host). The slave stays a
plain pythonfmu :class:`~pythonfmu.Fmi2Slave`: the same class runs under pythonfmu's own
binary (the fallback for machines without a C compiler). Importing this package imports
nothing.

The two programs
----------------
``binaries/<platform>/<model>.so`` (``loader.c``) is the library a host loads. It has no Python
in it and needs only the C library, so any host can load it, whatever Python (if any) runs
there. Each ``fmi2Instantiate`` reads ``resources/bridge.txt`` and starts
``binaries/<platform>/<model>_runtime`` (``runtime.c``) as a child process, in a process group
of its own, with a socket pair and a shared memory (a memfd) and an environment of three
variables at most (the BLAS kernel's choice ``OPENBLAS_CORETYPE``/``OPENBLAS_L2_SIZE`` if the
host sets them, ``LD_LIBRARY_PATH`` for the FMU's own libraries, one BLAS thread). The runtime
loads the libpython that bridge.txt names, starts an isolated interpreter (home and module
search path from bridge.txt, no site, no bytecode written, UTF-8 mode, no signal handlers) and
runs :func:`.server.main`. Where it cannot start (a library that does not load, a C library too
old, a damaged resource), it answers the host's first request with the reason, and
``fmi2Instantiate`` logs it and returns NULL.

bridge.txt names one of two Pythons (``runtime``): ``bundled``, the FMU's own in
``resources/python/`` (libpython, the standard-library modules and the packages the model
imports, found by the build's probe: railride.fmi.runtime), so that the FMU runs where no
Python is installed and declares ``needsExecutionTool="false"``; or ``machine``, the building
machine's, by absolute paths (``railride build-fmu --machine-bound``: small, runs only there).

Why a child process, not the host's interpreter nor a second one in the host's process: the
model's Python then never mixes with a Python host's (another version, another numpy, a
pythonfmu FMU using the host's interpreter, two of our FMUs, each in a runtime of its own); a
crash of the model ends the runtime, not the host (the instance's calls then return
fmi2Fatal); and the host's exit needs nothing from Python. A second interpreter in the host's
process through ``dlmopen`` was measured and refused: a pybind11 extension module (scipy.fft)
aborted in ``PyGILState_Release`` there, and a C host with two such namespaces crashed at exit
(pthread keys and TLS of two C libraries in one process). The price of a process is a round
trip per call that reaches the model (tens of microseconds); the engine below keeps the steps
off it.

The protocol (bridge.h; :mod:`.server`)
---------------------------------------
Every message is a length and its bytes. A request carries the operation (one per FMI call
that needs the model, and ``OP_ENGINE``), the number of steps the host took itself since the
last request and the time they reached, and the inputs set in step mode since then; a reply
the call's status, the bridge's state and time, the log messages (status, category, text) that
the host passes to its logger, and the call's results. The shared memory holds:

- the instance's Reals by value reference with a flag each: while ``valid[vr]`` is 1,
  ``reals[vr]`` is what ``fmi2GetReal`` returns for ``vr``, answered by the host alone;
- the engine, with which the host takes steps itself: the slave's exact discretisation for
  one step size, ``x <- Phi x + G_prev s_prev + G_next s_next + G_held u`` and the outputs
  ``y = C x + D_next s_next + D_held u``, the state, the held inputs ``u`` (the actuator forces;
  with an external track its axle inputs too) and, for the internal track, a block of its
  signals ``s`` (the axle displacements and velocities at the end of each of the next steps,
  32 at first, doubling up to 1024 while they are used up).

The host's ``fmi2DoStep`` makes the bridge's checks of the call (step mode, a positive finite
step, the time where the last step ended) and the simulator's of its time (the step size of
the engine, the end time of the block's next row), then computes the step in C: a few hundred
multiply-adds, no call to the runtime. An input set in step mode goes into ``u`` at once and to
the runtime with the next request. When the block is used up, the step size changes or the
first step comes, the host asks the runtime for a new engine (``OP_ENGINE``); only what the
host cannot take (a refused call, a non-finite output) goes to the runtime as the call itself,
and the runtime answers with the bridge's status and message. Every request first hands the
runtime the state the host reached (``Bridge.advance``), so that ``fmi2GetFMUstate`` and every
other call see the state as it is. So the runtime is called once per block, and every step
of a run is taken by the same arithmetic, whatever the blocks or the calls between steps.
The runtime is idle while its host steps: after the reply to an ``OP_ENGINE`` it has the slave
compute the track of the block that follows (``fmi_prefetch``), on the other core, so that
the next ``OP_ENGINE`` costs a copy instead of the track's synthesis (a millisecond a block).

What a slave may provide
------------------------
Any pythonfmu slave works: the bridge validates each call (value references, types,
causality, variability, the FMI state machine, the communication time and step) and then
calls the slave's own pythonfmu methods. After ``exit_initialization_mode``, each step,
each set in step mode and ``set_state`` it copies the slave's Real outputs into
``Bridge.reals`` through their pythonfmu getters. A slave can skip that copy by keeping
its Real variables in one array itself:

- ``fmi_reals``: a float64 numpy array indexed by value reference, changed only in place;
- ``fmi_mirrored_reals``: the value references whose ``fmi_reals`` entry is their current
  value whenever the slave is initialised (from the end of ``exit_initialization_mode``
  until a reset), e.g. every output.

and have the host take its steps:

- ``fmi_engine_capacity``: the largest engine, (states, track signals, steps of a block);
- ``fmi_engine(current_time, step_size)``: (an engine for steps of ``step_size`` [s] from
  ``current_time`` [s] on, the value references of its held inputs, their values); the engine
  as :class:`railride_model.simulation.Engine` has it;
- ``fmi_prefetch()`` (optional): called after an engine was handed over, before the next
  request: prepare what the next ``fmi_engine`` will likely need (an exception is ignored);
- ``fmi_advance(steps, time, x, previous)``: the host took ``steps`` steps of the engine,
  reaching the state ``x`` and the track signals ``previous`` at ``time`` [s] (its outputs
  are in ``fmi_reals`` already).

Exceptions: a ``ValueError`` or ``ArithmeticError`` (a user's bad value, a diverging run)
is reported as its message; any other exception with its traceback. An exception in
``exit_initialization_mode`` or ``do_step`` puts the instance in the error state (only
getters, ``fmi2Reset``, ``fmi2SetFMUstate``, ``fmi2Terminate`` and ``fmi2FreeInstance``
are then allowed); refused calls (a bad step size, time going back, an unknown value
reference, a fixed parameter set too late) leave it as it was. Warnings of the model reach
the host's logger as fmi2Warning messages, never its standard error.
"""
