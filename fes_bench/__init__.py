"""fes-bench: a musculoskeletal simulation workbench for FES controller design."""

__version__ = "0.1.0"
