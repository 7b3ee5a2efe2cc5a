"""Analysis of simulated runs: results and their tables, whole-frame estimates from sampled
streams, the auxiliary cost model, and timelines.
"""
