"""numba's kernel cache kept true to its sources (`streamray_des.kernel.kernel_sources`)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from streamray_des.kernel import kernel_sources
from streamray_des.kernel.kernel_sources import cached_kernel_files, refresh, sources_digest


def _tree(root: Path) -> Path:
    """A project tree: one module and one cached kernel in each package."""
    for package in kernel_sources.PACKAGES:
        cache = root / package / "__pycache__"
        cache.mkdir(parents=True)
        (root / package / "rules.py").write_text("RULE = 1\n")
        (cache / "rules.rule-1.py311.nbi").write_bytes(b"index")
        (cache / "rules.rule-1.py311.1.nbc").write_bytes(b"data")
    return root / "stamp"


def test_cached_kernels_are_dropped_when_any_source_changes(tmp_path: Path) -> None:
    stamp = _tree(tmp_path)
    count = 2 * len(kernel_sources.PACKAGES)
    assert len(cached_kernel_files(tmp_path)) == count
    assert refresh(tmp_path, stamp)  # no digest on record: compiled from unknown sources
    assert cached_kernel_files(tmp_path) == []
    assert stamp.read_text() == sources_digest(tmp_path)
    _tree(tmp_path / "again")
    stamp = tmp_path / "again" / "stamp"
    refresh(tmp_path / "again", stamp)
    (tmp_path / "again" / "components" / "__pycache__" / "k.nbi").write_bytes(b"new")
    assert not refresh(tmp_path / "again", stamp)  # same sources: the cache stays
    assert len(cached_kernel_files(tmp_path / "again")) == 1
    (tmp_path / "again" / "workloads" / "rules.py").write_text("RULE = 2\n")
    assert refresh(tmp_path / "again", stamp)  # another package's source changed
    assert cached_kernel_files(tmp_path / "again") == []


def test_the_digest_covers_every_package_and_every_byte(tmp_path: Path) -> None:
    _tree(tmp_path)
    before = sources_digest(tmp_path)
    (tmp_path / "scenes" / "rules.py").write_text("RULE = 1 \n")
    assert sources_digest(tmp_path) != before
    (tmp_path / "scenes" / "__pycache__" / "x.py").write_text("not a source\n")
    changed = sources_digest(tmp_path)
    assert sources_digest(tmp_path) == changed


@pytest.mark.slow
def test_an_edited_rule_reaches_a_kernel_of_another_module_that_inlines_it(
    tmp_path: Path,
) -> None:
    """numba alone keeps the caller's stale cache when only the inlined rule's module changes;
    with `refresh` the caller is compiled afresh."""
    package = tmp_path / "components"
    package.mkdir()
    (package / "__init__.py").write_text("")
    rule = package / "rule.py"
    rule.write_text(
        "from numba import njit\n\n@njit(cache=True, inline='always')\ndef cycles(x):\n"
        "    return x + 1\n"
    )
    (package / "caller.py").write_text(
        "from numba import njit\nfrom components.rule import cycles\n\n"
        "@njit(cache=True)\ndef run(x):\n    return cycles(x)\n"
    )
    script = textwrap.dedent(
        f"""
        import sys
        sys.path.insert(0, {str(tmp_path)!r})
        from pathlib import Path
        from streamray_des.kernel.kernel_sources import refresh
        if sys.argv[1] == "refresh":
            refresh(Path({str(tmp_path)!r}), Path({str(tmp_path / "stamp")!r}))
        from components.caller import run
        print(run(1))
        """
    )

    def run(mode: str) -> str:
        out = subprocess.run(
            [sys.executable, "-c", script, mode], capture_output=True, text=True, check=True
        )
        return out.stdout.strip()

    assert run("refresh") == "2"
    rule.write_text(rule.read_text().replace("x + 1", "x + 10"))
    assert run("plain") == "2"  # numba alone: the caller's cached kernel holds the old rule
    assert run("refresh") == "11"


def test_the_digest_is_hashed_again_only_when_a_source_stat_changes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    stamp = _tree(tmp_path)
    record = stamp.with_name(f"{stamp.name}.stat")
    digest = sources_digest(tmp_path)
    assert kernel_sources.current_digest(tmp_path, stamp) == digest
    assert not record.exists()  # sources written just now: their stat is not trusted yet
    monkeypatch.setattr(kernel_sources, "RACY_S", -1e9)  # as if written long ago
    assert kernel_sources.current_digest(tmp_path, stamp) == digest
    assert record.exists()

    def no_hash(root: Path) -> str:
        raise AssertionError("hashed although no source's stat changed")

    with monkeypatch.context() as patch:
        patch.setattr(kernel_sources, "sources_digest", no_hash)
        assert kernel_sources.current_digest(tmp_path, stamp) == digest
    (tmp_path / "streamray_des" / "machine" / "rules.py").write_text("RULE = 10\n")
    assert kernel_sources.current_digest(tmp_path, stamp) == sources_digest(tmp_path) != digest
    (tmp_path / "scenes" / "new.py").write_text("")
    assert kernel_sources.current_digest(tmp_path, stamp) == sources_digest(tmp_path)
