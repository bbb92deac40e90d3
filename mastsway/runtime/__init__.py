"""The process a run lives in: its memory and time budget, its workers' lifetimes, the
compiled-kernel cache and the socket of the warm command server."""
