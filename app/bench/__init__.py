"""The benchmarks behind ``accelcal bench NAME``: each prints a table of measured numbers beside
its baseline (solvers, detection, session_io, guidance, accuracy profiles, devices, firmware,
batch, store, gui, startup). Speed targets live here, not in timed tests.

May import anything of the project; nothing of the product imports these.
"""
