"""Per-run status codes written by the kernels (the host maps them to messages: engine.STATUS_MESSAGES)."""
STATUS_OK = 0
STATUS_NEWTON = 1      # Newton did not converge within max_newton iterations
STATUS_NONFINITE = 2   # NaN/Inf appeared in the state
STATUS_SINGULAR = 3    # zero pivot in the Newton or rate system
STATUS_CROSSED = 4     # steric contact on, yet two interior segments crossed within one step
