"""The documentation's code runs as written: every `streamray` command line in a code block
parses, every ``--set key=value`` names a real parameter, every sweep file in SWEEP.md plans
its points, and the scene-file example loads. (KERNEL.md's Python blocks run in
`tests/streamray_des/test_kernel_md.py`; the README's quick start in `test_quick_start.py`.)"""

from __future__ import annotations

import re
import shlex
import shutil
from pathlib import Path

import numpy as np
import pytest

from streamray_des.cli import build_parser, main
from streamray_des.machine.config import load_config

ROOT = Path(__file__).resolve().parent.parent
DOCS = sorted(
    p
    for p in [
        ROOT / "README.md",
        *ROOT.glob("*/README*.md"),
        *ROOT.glob("streamray_des/*/*.md"),
        ROOT / "docs" / "EXTENDING.md",
    ]
    if p.is_file()
)
#: Placeholders the docs use for "some key" (not parameters).
PLACEHOLDERS = {"key", "k", "KEY"}
#: A synopsis's placeholders, and a value each stands for when the line is parsed.
SAMPLE_VALUES = {"SCENE": "cornell", "N": "8", "S": "1", "K|all": "all", "WxH": "8x8",
                 "DIR": "out", "key=value": "simd_width=8", "...": ""}  # fmt: skip
#: `--set` examples the docs give as errors on purpose.
DOCUMENTED_ERRORS = {"afu.banks=16": "is set by ray_buffer.banks"}


def code_blocks(path: Path) -> list[tuple[str, str]]:
    """(language, text) of every fenced code block of `path`."""
    return re.findall(r"^```(\w*)\n(.*?)^```", path.read_text(encoding="utf-8"), re.S | re.M)


def command_lines() -> list[tuple[str, str]]:
    """(doc, line) for every `streamray ...` line in a code block; a synopsis's optional
    parts ``[--x X]`` are kept, without their brackets."""
    found = []
    for doc in DOCS:
        for _, text in code_blocks(doc):
            for line in text.splitlines():
                line = line.split("#", 1)[0].strip()
                line = re.sub(r"^(\.venv/bin/)?", "", line)
                if line.startswith("streamray "):
                    found.append((doc.name, line.replace("[", "").replace("]", "")))
    return found


def set_examples() -> list[tuple[str, str]]:
    """(doc, key=value) for every ``--set key=value`` written anywhere in the docs."""
    found = []
    for doc in DOCS:
        for match in re.finditer(r"--set ([\w.]+=[\w.\-]+)", doc.read_text(encoding="utf-8")):
            if match.group(1).split("=")[0] not in PLACEHOLDERS:
                found.append((doc.name, match.group(1)))
    return found


def test_the_docs_have_examples_to_check() -> None:
    assert len(command_lines()) >= 5 and len(set_examples()) >= 3


@pytest.mark.parametrize(("doc", "line"), command_lines())
def test_every_documented_command_line_parses(doc: str, line: str) -> None:
    argv = [SAMPLE_VALUES.get(word, word) for word in shlex.split(line)[1:]]
    argv = [word for word in argv if word]
    try:
        build_parser().parse_args(argv)
    except SystemExit as exit_:  # argparse refused it
        pytest.fail(f"{doc}: `{line}` does not parse (exit {exit_.code})")


@pytest.mark.parametrize(("doc", "assignment"), set_examples())
def test_every_documented_set_names_a_real_parameter(doc: str, assignment: str) -> None:
    from streamray_des.kernel.errors import BadInputError

    if assignment in DOCUMENTED_ERRORS:
        with pytest.raises(BadInputError, match=DOCUMENTED_ERRORS[assignment]):
            load_config(overrides=[assignment])
        return
    load_config(overrides=[assignment])


def test_sweep_md_sweep_files_plan_their_points(tmp_path: Path, capsys) -> None:
    blocks = [text for lang, text in code_blocks(ROOT / "streamray_des" / "cli" / "SWEEP.md")]
    sweeps = [text for lang, text in code_blocks(ROOT / "streamray_des" / "cli" / "SWEEP.md")
              if lang == "toml"]  # fmt: skip
    assert len(sweeps) == 2 and blocks
    (tmp_path / "arch.toml").write_text("")  # the file the first example names
    shutil.copy(ROOT / "tests" / "components" / "data" / "dram_small.trace", tmp_path)
    for number, text in enumerate(sweeps):
        path = tmp_path / f"sweep{number}.toml"
        path.write_text(text)
        status = main(["sweep", str(path), "--out", str(tmp_path / f"out{number}"), "--dry-run"])
        assert status == 0, capsys.readouterr().err
        assert len(capsys.readouterr().out.splitlines()) > 1  # its grid's points


def test_scenes_readme_scene_file_loads(tmp_path: Path) -> None:
    from scenes import load_scene

    (toml,) = [text for lang, text in code_blocks(ROOT / "scenes" / "README.md") if lang == "toml"]
    mesh = tmp_path / "bunny.ply"  # the mesh the example names: one triangle
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    header = (
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
    )
    body = "\n".join(" ".join(str(c) for c in v) for v in vertices) + "\n3 0 1 2\n"
    mesh.write_text(header + body)
    path = tmp_path / "scene.toml"
    path.write_text(toml)
    scene = load_scene(path)
    assert scene.triangle_count == 1 and scene.render.spp == 16
