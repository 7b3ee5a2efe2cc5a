"""docs/EXTENDING.md's worked example and its test run as written (the guide cannot drift)."""

from __future__ import annotations

import re
import sys
import types
from pathlib import Path

import pytest

GUIDE = Path(__file__).resolve().parent.parent / "docs" / "EXTENDING.md"


@pytest.mark.slow
def test_extending_md_example_runs() -> None:
    blocks = re.findall(r"```python\n(.*?)```", GUIDE.read_text(encoding="utf-8"), flags=re.DOTALL)
    assert len(blocks) == 2
    module = types.ModuleType("extending_md_example")
    sys.modules[module.__name__] = module
    try:
        exec(compile("\n".join(blocks), str(GUIDE), "exec", dont_inherit=True), module.__dict__)
        tests = [value for name, value in vars(module).items() if name.startswith("test_")]
        assert tests
        for test in tests:
            test()
    finally:
        del sys.modules[module.__name__]
