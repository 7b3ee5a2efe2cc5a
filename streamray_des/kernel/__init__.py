"""The simulation kernel: blocks, ports and links, parameters, statistics, traces, clocks, and
the two hosts that run block logics (SimPy, and the fast event engine).

The bottom layer: it imports nothing else of the project.
"""
