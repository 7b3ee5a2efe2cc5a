"""The architecture config: defaults, presets, short sweep names, TOML files."""

from __future__ import annotations

import json

import pytest

from streamray_des.kernel.params import ConfigError, describe, resolve_dotted
from streamray_des.machine.config import (
    PRESETS,
    SHORT_NAMES,
    ArchConfig,
    CoreConfig,
    load_config,
    preset,
)


def test_paper_preset_is_table_2():
    paper = preset("paper")
    core = paper.core
    assert core.clock_mhz == 500.0 and core.simd_width == 12
    assert paper.ray_buffer.buffer_kb == 512 and paper.ray_buffer.buffer_access_cycles == 2
    assert paper.interconnect.interconnect == "neighbours"
    assert paper.interconnect.interconnect_delay_cycles == 1
    assert core.integer_units == "ray_engine" and core.stream_size == "64x64"
    assert paper.ray_buffer.banks == 12  # one bank per lane
    assert core.stream_width * core.stream_height == 4096
    assert core.clock().period_ns == 2.0
    assert preset("paper").frame.primary_rays == 1024 * 1024 * 64


def test_variant_presets():
    fast = preset("paper_750mhz")
    assert fast.core.clock_mhz == 750.0 and fast.interconnect.interconnect_delay_cycles == 2
    assert preset("traditional").core.integer_units == "filter_engine"
    assert preset("full_interconnect").interconnect.interconnect == "full"
    assert preset("simple_interconnect").interconnect.interconnect == "simple"
    assert preset("simple_interconnect").afu.interconnect == "simple"  # the repeat follows
    for name in PRESETS:
        assert isinstance(preset(name), ArchConfig)


def test_unknown_preset():
    with pytest.raises(ConfigError, match="unknown preset; choose one of paper"):
        preset("nope")


def test_every_parameter_has_unit_and_reason():
    for doc in describe(ArchConfig()):
        assert doc.unit and doc.why, doc.name


def test_short_names_reach_their_fields():
    for dotted in SHORT_NAMES.values():
        resolve_dotted(ArchConfig(), dotted)  # raises if the dotted name is stale
    config = load_config(
        overrides=[
            "simd_width=16",
            "stream_size=32x32",
            "buffer_kb=256",
            "banks=32",
            "interconnect=full",
            "interconnect_delay_cycles=2",
            "integer_units=filter_engine",
            "clock_mhz=750",
            "cores=4",
        ]
    )
    core, buffer, network = config.core, config.ray_buffer, config.interconnect
    assert (core.simd_width, core.stream_size, buffer.buffer_kb, buffer.banks) == (
        16,
        "32x32",
        256,
        32,
    )
    assert (network.interconnect, network.interconnect_delay_cycles) == ("full", 2)
    assert (core.integer_units, core.clock_mhz, core.cores) == ("filter_engine", 750.0, 4)
    assert core.stream_width * core.stream_height == 1024
    # every repeat of a parameter carries its owner's value
    assert config.afu.simd_width == config.interconnect.simd_width == buffer.simd_width == 16
    assert config.afu.banks == config.interconnect.banks == 32
    assert config.afu.integer_units == config.interconnect.integer_units == "filter_engine"
    assert config.afu.interconnect == "full"


def test_stream_assembly_is_the_afus_and_the_interconnect_follows_it():
    assert load_config().afu.stream_assembly == "aligned"  # the default: Section 3's assembly
    config = load_config(overrides=["afu.stream_assembly=in_place"])
    assert config.afu.stream_assembly == config.interconnect.stream_assembly == "in_place"
    with pytest.raises(ConfigError, match=r"is set by afu.stream_assembly"):
        load_config(overrides=["interconnect.stream_assembly=aligned"])
    with pytest.raises(ConfigError, match=r"afu.stream_assembly"):
        load_config(overrides=["afu.stream_assembly=partitioned"])


def test_the_bank_width_is_the_ray_buffers_and_the_spill_pass_follows_it():
    """One bank width: the AFU's and interconnect's block split and the spill pass's accesses
    per record (`filter_accelerator.bank_port_bytes`) all take `ray_buffer.bank_width_bytes`."""
    config = load_config(overrides=["ray_buffer.bank_width_bytes=16"])
    assert config.filter_accelerator.bank_port_bytes == 16
    assert config.afu.bank_width_bytes == config.interconnect.bank_width_bytes == 16
    with pytest.raises(ConfigError, match=r"is set by ray_buffer.bank_width_bytes"):
        load_config(overrides=["filter_accelerator.bank_port_bytes=16"])


def test_banks_follow_simd_width_unless_set():
    assert load_config(overrides=["simd_width=8"]).ray_buffer.banks == 8
    assert load_config(overrides=["simd_width=8", "banks=64"]).ray_buffer.banks == 64
    assert load_config(overrides=["banks=64", "simd_width=8"]).ray_buffer.banks == 64
    assert load_config(overrides=["simd_width=16"]).afu.banks == 16


def test_a_repeated_field_is_set_only_through_its_owner(tmp_path):
    with pytest.raises(ConfigError, match=r"--set: afu.banks: is set by ray_buffer.banks"):
        load_config(overrides=["afu.banks=16"])
    with pytest.raises(ConfigError, match=r"interconnect.simd_width: is set by core.simd_width"):
        load_config(overrides=["interconnect.simd_width=8"])
    path = tmp_path / "arch.toml"
    path.write_text("[afu]\ninterconnect = 'full'\n")
    with pytest.raises(ConfigError, match=r"afu.interconnect: is set by interconnect.interconnect"):
        load_config(path)
    # a file may set the lanes and the banks together (the lanes are applied first)
    path.write_text("[core]\nsimd_width = 8\n[ray_buffer]\nbanks = 8\n")
    assert load_config(path).ray_buffer.banks == 8
    with pytest.raises(ConfigError, match=r"banks: 8 < simd_width 12"):
        load_config(overrides=["banks=8"])


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("simd_width=0", "--set: simd_width: must be >= 1"),
        ("simd_width=twelve", "--set: simd_width: must be an integer"),
        ("stream_size=64", "--set: stream_size: must be WIDTHxHEIGHT"),
        ("interconnect=mesh", "--set: interconnect: must be one of 'neighbours', 'full'"),
        ("clock_mhz=-5", "--set: clock_mhz: must be >= 1"),
        ("core.simd_widht=4", "--set: core.simd_widht: unknown parameter"),
    ],
)
def test_bad_overrides(override, message):
    with pytest.raises(ConfigError) as info:
        load_config(overrides=[override])
    assert str(info.value).startswith(message)


def test_toml_file_with_preset_and_overrides(tmp_path):
    path = tmp_path / "arch.toml"
    path.write_text('preset = "paper_750mhz"\n[core]\nsimd_width = 16\n')
    config = load_config(path, overrides=["buffer_kb=1024"])
    assert config.core.clock_mhz == 750.0 and config.interconnect.interconnect_delay_cycles == 2
    assert config.core.simd_width == 16 and config.ray_buffer.buffer_kb == 1024


def test_toml_unknown_key_names_file_and_key(tmp_path):
    path = tmp_path / "arch.toml"
    path.write_text("[ray_buffer]\nbuffer_kb = 256\nbufer_kb = 256\n")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(info.value).startswith(f"{path}: ray_buffer.bufer_kb: unknown key")
    path.write_text("[cor]\nsimd_width = 16\n")
    with pytest.raises(ConfigError, match=r"cor: unknown key"):
        load_config(path)
    path.write_text('preset = "fastest"\n')
    with pytest.raises(ConfigError, match=r"preset: unknown preset 'fastest'"):
        load_config(path)


def test_to_dict_is_json_ready_and_complete():
    data = json.loads(json.dumps(ArchConfig().to_dict()))
    assert data["core"]["simd_width"] == 12 and data["ray_buffer"]["banks"] == 12
    assert set(data["core"]) == {doc.name.split(".")[1] for doc in describe(CoreConfig(), "x.")}
