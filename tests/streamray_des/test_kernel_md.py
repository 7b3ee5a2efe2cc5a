"""KERNEL.md's example block and its test run as written (the guide cannot drift)."""

from __future__ import annotations

import re
import sys
import types
from pathlib import Path

import streamray_des

GUIDE = Path(streamray_des.__file__).parent / "kernel" / "KERNEL.md"


def test_kernel_md_example_runs():
    blocks = re.findall(r"```python\n(.*?)```", GUIDE.read_text(), flags=re.DOTALL)
    assert len(blocks) == 2
    module = types.ModuleType("kernel_md_example")
    sys.modules[module.__name__] = module  # dataclasses and type hints look the module up
    try:
        code = compile("\n".join(blocks), str(GUIDE), "exec", dont_inherit=True)
        exec(code, module.__dict__)
        tests = [value for name, value in vars(module).items() if name.startswith("test_")]
        assert tests
        for test in tests:
            test()
    finally:
        del sys.modules[module.__name__]
