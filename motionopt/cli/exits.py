"""Exit codes of the ``motionopt`` command."""

EXIT_OK = 0  # converged, or the command succeeded
EXIT_NOT_CONVERGED = 1  # finished without converging; the result is still written and says why
EXIT_BAD_INPUT = 2  # bad input or usage: one line `motionopt: error: ...` on stderr, nothing written
EXIT_INTERRUPTED = 130  # Ctrl-C or SIGTERM: the best iterate so far is written, marked interrupted
