"""The machine: the architecture configuration, the builder that wires the blocks of
`components` into cores for either fidelity, and the replay of recorded ray-stream workloads.
"""
