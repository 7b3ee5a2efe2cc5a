"""The micro-code store kept on disk (`streamray_des.machine.microcode_cache`): a later process
reads what an earlier one built, and any other parameters or sources build afresh."""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest

from components.kernel_control import MicroCodeStore
from components.kernel_schedule import ExecutionUnitsConfig
from streamray_des.machine import microcode_cache
from streamray_des.machine.microcode_cache import store_path, stored_microcode


def small_store() -> MicroCodeStore:
    """A store of one cheap kernel (a real catalogue build, in milliseconds)."""
    return MicroCodeStore.from_catalogue(ExecutionUnitsConfig(), kernels=["miss"])


class Builds:
    """A build function that counts its calls."""

    def __init__(self) -> None:
        self.calls = 0

    def __call__(self) -> MicroCodeStore:
        self.calls += 1
        return small_store()


def test_a_second_process_reads_the_store_the_first_built(tmp_path: Path) -> None:
    build = Builds()
    first = stored_microcode(("units", 1), build, tmp_path)
    assert build.calls == 1 and store_path(("units", 1), tmp_path).is_file()
    second = stored_microcode(("units", 1), build, tmp_path)
    assert build.calls == 1
    assert second is not first and second.kernels == first.kernels == small_store().kernels


def test_other_parameters_or_sources_build_afresh(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    build = Builds()
    stored_microcode(("units", 1), build, tmp_path)
    stored_microcode(("units", 2), build, tmp_path)
    assert build.calls == 2
    monkeypatch.setattr(microcode_cache, "sources_digest", lambda: "an edited kernel")
    assert not store_path(("units", 1), tmp_path).exists()
    stored_microcode(("units", 1), build, tmp_path)
    assert build.calls == 3


def test_a_damaged_file_is_rebuilt_and_replaced(tmp_path: Path) -> None:
    path = store_path("key", tmp_path)
    path.write_bytes(b"not a pickle")
    build = Builds()
    store = stored_microcode("key", build, tmp_path)
    assert build.calls == 1 and store.kernels == small_store().kernels
    assert pickle.loads(path.read_bytes()).kernels == store.kernels


def test_an_unwritable_place_still_gives_the_store(tmp_path: Path) -> None:
    blocker = tmp_path / "a file"
    blocker.write_text("")
    build = Builds()
    store = stored_microcode("key", build, blocker / "cache")
    assert build.calls == 1 and store.kernels == small_store().kernels
    assert list(tmp_path.iterdir()) == [blocker]


def open_source(path: str) -> str:
    """A source file of the project, by its path from the repository's root."""
    return (Path(__file__).resolve().parents[2] / path).read_text()


def test_the_digest_covers_every_module_the_micro_code_is_built_from() -> None:
    import grimp

    graph = grimp.build_graph(
        "streamray_des", "components", "workloads", "scenes", exclude_type_checking_imports=True
    )
    built_from = {"components.kernel_control", "components.kernel_catalogue"}
    for module in set(built_from):
        built_from |= graph.find_upstream_modules(module)
    covered = tuple(package.replace("/", ".") for package in microcode_cache.SOURCE_PACKAGES)
    # `streamray_des` itself holds only `__version__`, which a workload file's provenance
    # reads (`workloads.workload_format.code_version`); no micro-code depends on it
    assert open_source("streamray_des/__init__.py").count("=") == 1
    built_from.discard("streamray_des")
    assert sorted(name for name in built_from if not name.startswith(covered)) == []


def test_a_build_from_edited_sources_removes_the_old_stores(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    build = Builds()
    monkeypatch.setattr(microcode_cache, "sources_digest", lambda: "0" * 64)
    old = [store_path(key, tmp_path) for key in ("a", "b")]
    for key in ("a", "b"):
        stored_microcode(key, build, tmp_path)
    assert all(path.is_file() for path in old)
    monkeypatch.setattr(microcode_cache, "sources_digest", lambda: "1" * 64)
    stored_microcode("a", build, tmp_path)
    assert sorted(tmp_path.iterdir()) == [store_path("a", tmp_path)]
