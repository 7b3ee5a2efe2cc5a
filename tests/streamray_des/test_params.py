"""Config dataclasses: declared fields, validation, TOML overlay, --set parsing."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import pytest

from streamray_des.kernel.errors import BadInputError
from streamray_des.kernel.params import (
    Config,
    ConfigError,
    apply_overrides,
    describe,
    merge_mapping,
    param,
    read_toml,
    section_doc,
)


def _even(value: int) -> str | None:
    return None if value % 2 == 0 else "must be even"


@dataclass(frozen=True)
class BankConfig(Config):
    access_cycles: int = param(2, "cycles", "Table 2", min=1, max=16)
    ports: int = param(1, "ports", "single-ported banks", choices=(1, 2))
    row_bytes: int = param(64, "bytes", "one line", check=_even)
    energy_pj: float = param(1.5, "pJ/access", "CACTI-style figure", min=0)
    mode: Literal["open", "closed"] = param("open", "policy", "open page")
    enabled: bool = param(True, "flag", "on by default")
    lanes: tuple[int, ...] = param((0, 1), "lane ids", "two lanes")
    limit: int | None = param(None, "requests (None: unbounded)", "no limit by default", min=1)

    def validate(self) -> None:
        if self.ports == 2 and self.access_cycles < 2:
            raise ConfigError(None, "access_cycles", "dual-ported banks need >= 2 cycles")


@dataclass(frozen=True)
class SystemConfig(Config):
    bank: BankConfig = field(default_factory=BankConfig, metadata=section_doc("one bank"))
    name: str = param("sys", "name", "a label")


def test_defaults_and_to_dict():
    config = SystemConfig()
    assert config.to_dict() == {
        "bank": {
            "access_cycles": 2,
            "ports": 1,
            "row_bytes": 64,
            "energy_pj": 1.5,
            "mode": "open",
            "enabled": True,
            "lanes": [0, 1],
            "limit": None,
        },
        "name": "sys",
    }
    docs = {doc.name: doc for doc in describe(config)}
    assert docs["bank.access_cycles"].unit == "cycles" and docs["bank.access_cycles"].why
    assert docs["bank.energy_pj"].value == 1.5


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"access_cycles": 0}, "access_cycles: must be >= 1 cycles, got 0"),
        ({"access_cycles": 17}, "access_cycles: must be <= 16 cycles, got 17"),
        ({"access_cycles": "2"}, "access_cycles: must be an integer, got '2'"),
        ({"access_cycles": True}, "access_cycles: must be an integer, got True"),
        ({"ports": 3}, "ports: must be one of 1, 2, got 3"),
        ({"row_bytes": 63}, "row_bytes: must be even, got 63"),
        ({"mode": "lazy"}, "mode: must be one of 'open', 'closed', got 'lazy'"),
        ({"enabled": 1}, "enabled: must be true or false, got 1"),
        ({"limit": 0}, "limit: must be >= 1"),
        ({"lanes": (0, "x")}, "lanes: must be a list of an integer"),
        ({"ports": 2, "access_cycles": 1}, "access_cycles: dual-ported banks need >= 2 cycles"),
    ],
)
def test_validation_errors_are_clear(changes, message):
    with pytest.raises(ConfigError) as info:
        BankConfig(**changes)
    assert message in str(info.value)
    assert isinstance(info.value, BadInputError)


def test_ints_widen_to_float_and_lists_to_tuples():
    config = BankConfig(energy_pj=2, lanes=[3, 4])  # type: ignore[arg-type]
    assert config.energy_pj == 2.0 and isinstance(config.energy_pj, float)
    assert config.lanes == (3, 4)


def test_undeclared_field_is_a_programming_error():
    @dataclass(frozen=True)
    class Sloppy(Config):
        depth: int = 4

    with pytest.raises(TypeError, match=r"Sloppy\.depth must be declared with param"):
        Sloppy()


def test_param_needs_unit_and_reason():
    with pytest.raises(TypeError, match="needs a unit and a reason"):
        param(1, "", "why")


def test_merge_mapping_rejects_unknown_key_naming_source_and_key():
    with pytest.raises(ConfigError, match=r"^arch\.toml: bank\.acess_cycles: unknown key"):
        merge_mapping(SystemConfig(), {"bank": {"acess_cycles": 3}}, "arch.toml")


def test_merge_mapping_value_errors_name_dotted_key():
    with pytest.raises(ConfigError, match=r"^f\.toml: bank\.access_cycles: must be >= 1"):
        merge_mapping(SystemConfig(), {"bank": {"access_cycles": 0}}, "f.toml")
    with pytest.raises(ConfigError, match=r"^f\.toml: bank: is a section"):
        merge_mapping(SystemConfig(), {"bank": 3}, "f.toml")


def test_toml_overlay(tmp_path):
    path = tmp_path / "arch.toml"
    path.write_text('name = "big"\n[bank]\naccess_cycles = 4\nlanes = [1, 2, 3]\n')
    config = merge_mapping(SystemConfig(), read_toml(path), path)
    assert config.name == "big" and config.bank.access_cycles == 4
    assert config.bank.lanes == (1, 2, 3) and config.bank.ports == 1


def test_toml_overlay_unknown_key_names_file_and_key(tmp_path):
    path = tmp_path / "arch.toml"
    path.write_text("[bank]\nbogus = 1\n")
    with pytest.raises(ConfigError) as info:
        merge_mapping(SystemConfig(), read_toml(path), path)
    assert info.value.source == str(path) and info.value.field == "bank.bogus"
    assert str(info.value).startswith(f"{path}: bank.bogus: unknown key")


def test_toml_overlay_bad_syntax_and_missing_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[bank\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        merge_mapping(SystemConfig(), read_toml(bad), bad)
    with pytest.raises(ConfigError, match="cannot read"):
        read_toml(tmp_path / "absent.toml")


def test_overrides_parse_by_type():
    config = apply_overrides(
        SystemConfig(),
        [
            "bank.access_cycles=5",
            "bank.energy_pj=0.25",
            "bank.mode=closed",
            "bank.enabled=false",
            "bank.lanes=4,5",
            "bank.limit=8",
            "name=x",
        ],
    )
    bank = config.bank
    assert (bank.access_cycles, bank.energy_pj, bank.mode, bank.enabled) == (
        5,
        0.25,
        "closed",
        False,
    )
    assert bank.lanes == (4, 5) and bank.limit == 8 and config.name == "x"
    assert apply_overrides(config, ["bank.limit=none"]).bank.limit is None


def test_overrides_with_aliases_and_errors():
    aliases = {"latency": "bank.access_cycles"}
    assert apply_overrides(SystemConfig(), ["latency=3"], aliases).bank.access_cycles == 3
    with pytest.raises(ConfigError, match=r"^--set: latency: must be an integer, got 'slow'"):
        apply_overrides(SystemConfig(), ["latency=slow"], aliases)
    with pytest.raises(ConfigError, match=r"^--set: latency: must be >= 1"):
        apply_overrides(SystemConfig(), ["latency=0"], aliases)
    with pytest.raises(ConfigError, match=r"^--set: bank\.nope: unknown parameter"):
        apply_overrides(SystemConfig(), ["bank.nope=1"])
    with pytest.raises(ConfigError, match="expected key=value"):
        apply_overrides(SystemConfig(), ["bank.access_cycles"])
    with pytest.raises(ConfigError, match="is a section"):
        apply_overrides(SystemConfig(), ["bank=1"])


def test_override_and_replace():
    config = apply_overrides(SystemConfig(), ["bank.ports=2"])
    assert config.bank.ports == 2
    assert config.bank.replace(ports=1).ports == 1
    with pytest.raises(ConfigError):
        config.bank.replace(access_cycles=1)
