"""Studies of the published experiments and of the model: code that only benchmarks/ and tests/
use, kept out of the installed library (docs/architecture.md)."""
