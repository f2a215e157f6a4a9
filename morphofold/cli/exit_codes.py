"""The exit codes of every ``morphofold`` command (and of ``python -m`` entry points).

0 success; 2 bad input (scenario, mesh, outline, ladder, data file, output folder, checkpoint),
reported as ONE line on stderr naming the file and the key or line, no traceback (``--debug``
adds it); 1 a simulation step that failed (one line), some sweep cases failed, a comparison
above its tolerance, or an internal error (traceback: a bug, please report it); 130 interrupted
(Ctrl-C or SIGTERM, 128 + SIGINT as shells report it; resume with ``morphofold resume DIR``).

No imports: anything may use these without loading the command line.
"""

__all__ = ["EXIT_OK", "EXIT_FAILED", "EXIT_ABOVE_TOLERANCE", "EXIT_INPUT", "EXIT_INTERRUPTED"]

EXIT_OK = 0
#: a step failed (its last good state written), some sweep cases failed, or a bug
EXIT_FAILED = 1
#: compare-tissuefolding: a run farther from TissueFolding's outputs than the tolerance
EXIT_ABOVE_TOLERANCE = 1
#: bad input: one line on stderr naming the file and the key
EXIT_INPUT = 2
#: Ctrl-C or SIGTERM (after a checkpoint of the last completed step)
EXIT_INTERRUPTED = 130
