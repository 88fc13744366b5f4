"""An example fes-bench plug-in package: the ``relay`` controller (``fes_bench_relay.controller``)."""
