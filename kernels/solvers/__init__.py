"""Linear solvers of the step and rate systems, one module each, one interface: ``make_solver(ctx,
drag=, flow=, torques=, forces=)`` returns ``factor_rates``, ``factor_step``, ``solve`` (``wp.func``s)
and ``factor_shape(n)`` sizes the per-run factor storage.  ``onchip`` runs the chain's fused
iteration on shared memory (its own stepping kernel)."""
