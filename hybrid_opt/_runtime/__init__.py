"""Private machinery shared by every stage: forked children, signals, environment switches,
the compiled-kernel cache and atomic file writes. Not part of the public API."""
