"""Files in and out: bounded reading of inputs, atomic writing of outputs, JSON-safe values."""
