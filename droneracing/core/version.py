"""The package version (one place; the package, results and exports record it)."""

__version__ = "0.1.0"
