"""Every command block of the README runs as written (issue 20, item 7).

The README's fenced blocks (```python, ```surf, ```bash / ```sh / plain ```) and its
indented command blocks are found by parsing README.md, so a new block is run (or
fails here) without touching this file. Each block runs in a fresh folder holding the
input files it names (a NIfTI head from nibabel's anatomical.nii, a raw scan, a bunny
in metres, particle files and frames): see ``INPUTS``.

Shell blocks run every ``surfels ...`` command through the installed CLI and require
exit status 0. Two commands are not run, by design: ``pip install -e .`` (the test runs
in the installed package, and tests download nothing) and ``bash scripts/test.sh``
(it runs this very suite); the test checks that the script exists and runs pytest.
The script block of "Modeling tools" is a syntax summary with ``[optional]`` parts: it
runs twice on a sheet, once without the optional parts and once with all of them. The
cluster block ("Many jobs and clusters") names a scheduler at ``tcp://HOST:8786`` that its
``dask scheduler`` / ``dask worker`` lines start: a local Dask cluster stands in for
those two lines, and its surfels commands run against it as written, the address put in.
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import trimesh

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
CLI = [sys.executable, "-c", "from surfels.cli import app; app()"]
#: Sections whose code blocks are not commands (a file tree).
NOT_COMMANDS = ("## Package map", "## Architecture")
#: What a shell block may contain that the test does not run (see the module).
NOT_RUN = ("pip install", "bash scripts/test.sh")
#: The placeholder scheduler of the cluster block, and the commands that start that
#: cluster (a local cluster stands in for them: see the module).
CLUSTER = "tcp://HOST:8786"
CLUSTER_STARTS = ("dask scheduler", "dask worker")
#: The first word of a line in an indented command block.
COMMAND_WORDS = ("surfels ", "dask ")


@dataclass
class Block:
    section: str
    kind: str          # python | surf | shell
    line: int          # where it starts in README.md
    text: str

    @property
    def id(self) -> str:
        return f"{self.section.lstrip('# ').split(' (')[0]}:{self.line}:{self.kind}"


def readme_blocks(text: str | None = None) -> list[Block]:
    """The README's code blocks: fenced ones, and indented ones whose every line is a
    ``surfels`` or ``dask`` command, at least one of them ``surfels`` (the command-line
    examples of the Morphing section, the cluster block)."""
    lines = (README.read_text() if text is None else text).splitlines()
    blocks, section, i = [], "", 0
    kinds = {"python": "python", "surf": "surf", "bash": "shell", "sh": "shell", "": "shell"}
    while i < len(lines):
        line = lines[i]
        if line.startswith("#"):
            section = line
        fence = re.match(r"^```(\w*)\s*$", line)
        if fence:
            j = i + 1
            while not lines[j].startswith("```"):
                j += 1
            if not section.startswith(NOT_COMMANDS):
                blocks.append(Block(section, kinds[fence.group(1)], i + 2,
                                    "\n".join(lines[i + 1:j])))
            i = j + 1
            continue
        if line.startswith("    ") and (i == 0 or not lines[i - 1].strip()):
            j = i
            while j < len(lines) and lines[j].startswith("    "):
                j += 1
            body = [ln[4:] for ln in lines[i:j]]
            if (all(ln.startswith(COMMAND_WORDS) for ln in body)
                    and any(ln.startswith("surfels ") for ln in body)):
                blocks.append(Block(section, "shell", i + 1, "\n".join(body)))
                i = j
                continue
        i += 1
    return blocks


BLOCKS = readme_blocks()


# ------------------------------------------------------------------ inputs
def _head(folder: Path) -> None:
    import nibabel

    from surfels import datasets

    nibabel.save(nibabel.load(datasets.anatomical()), folder / "head.nii.gz")
    fmri = Path(datasets.anatomical()).with_name("functional.nii")   # nibabel's 4-D series
    nibabel.save(nibabel.load(fmri), folder / "fmri.nii.gz")


def _scan(folder: Path) -> None:
    """A 256 x 256 x 128 uint16 raw scan (spacing 0.5, 0.5, 1 mm): a 10 mm ball of 1000."""
    i, j, k = np.ogrid[:256, :256, :128]
    r = np.sqrt(((i - 128) * 0.5) ** 2 + ((j - 128) * 0.5) ** 2 + ((k - 64) * 1.0) ** 2)
    np.where(r < 10.0, 1000, 0).astype("<u2").transpose(2, 1, 0).tofile(folder / "scan.raw")


def _bunny(folder: Path) -> None:
    """The Stanford bunny in metres (about 15 cm long), as the README's size 0.01 means."""
    from surfels import datasets

    try:
        mesh = trimesh.load(datasets.scanned_mesh("bunny"), force="mesh")
    except Exception:  # noqa: BLE001 - pymeshlab is a test extra; a stand-in will do
        mesh = trimesh.creation.icosphere(3, radius=1.0)
    mesh.apply_scale(0.155 / float(mesh.extents.max()))
    mesh.export(folder / "bunny.obj")


def _renderables(folder: Path) -> None:
    import surfels

    surfels.save(surfels.sphere(10.0), folder / "sphere.ply")
    surfels.save_mesh(surfels.triangulate(surfels.torus(8.0, 3.0, center=(25, 0, 0))),
                      folder / "torus.obj")
    (folder / "frames").mkdir()
    for k in range(4):   # what `surfels morph ... --out frames` writes
        surfels.save(surfels.sphere(6.0 + k), folder / "frames" / f"frame_{k:04d}.ply")
    surfels.save(surfels.sphere(9.0), folder / "frames" / "final.ply")


def _jobs(folder: Path) -> None:
    """A jobs file as "Many jobs and clusters" describes (its Python block's jobs that
    succeed), with its input."""
    import surfels

    surfels.save(surfels.sphere(6.0), folder / "ball.ply")
    (folder / "jobs.toml").write_text(
        '[[job]]\nname = "mesh"\nkind = "mesh"\nargs = "ball.ply ball.obj"\n'
        '[[job]]\nname = "points"\nkind = "sample"\nargs = "ball.ply points.ply --iterations 0 -q"\n')


#: A distinctive piece of a block's text -> what makes its inputs.
INPUTS = {"head.nii.gz": (_head, _scan, _bunny), "surfels render": (_renderables,),
          "surfels batch jobs.toml": (_jobs,)}


def _prepare(block: Block, folder: Path) -> None:
    for key, makers in INPUTS.items():
        if key in block.text:
            for make in makers:
                make(folder)


# ------------------------------------------------------------------ runners
def _run_cli(args: list[str], folder: Path) -> subprocess.CompletedProcess:
    res = subprocess.run(CLI + args, cwd=folder, capture_output=True, text=True, timeout=1500)
    assert res.returncode == 0, f"surfels {shlex.join(args)} -> {res.returncode}\n{res.stderr[-2000:]}"
    return res


def _run_shell(block: Block, folder: Path, cluster: bool = False) -> list[list[str]]:
    """Run a shell block's surfels commands; ``cluster``: a local cluster stands in for
    its ``dask scheduler`` / ``dask worker`` lines."""
    ran = []
    for line in block.text.splitlines():
        for command in line.split("&&"):
            words = shlex.split(command, comments=True)
            if not words:
                continue
            text = " ".join(words)
            if cluster and text.startswith(CLUSTER_STARTS):
                continue                                     # the local cluster stands in
            if text.startswith(NOT_RUN):
                if text == "bash scripts/test.sh":
                    script = (ROOT / "scripts" / "test.sh").read_text()
                    assert "python -m pytest" in script
                continue
            assert words[0] == "surfels", f"README line {block.line}: not a surfels command: {text}"
            _run_cli(words[1:], folder)
            ran.append(words[1:])
    return ran


def _check_minute(folder: Path) -> None:
    """"Python in a minute" saved a ball and meshed the torus its morph made."""
    assert (folder / "ball.ply").is_file()
    mesh = trimesh.load(folder / "torus.obj", force="mesh")
    assert mesh.is_watertight and mesh.euler_number == 0


#: Section -> what its Python block must have made.
CHECKS = {"## Python in a minute": _check_minute}


def _outputs(args: list[str]) -> list[str]:
    """The files a command says it writes (``--out X``, or sample/mesh's second name)."""
    outs = [args[i + 1] for i, a in enumerate(args[:-1]) if a == "--out"]
    if args[0] in ("sample", "mesh"):
        outs.append([a for a in args[1:] if not a.startswith("-")][1])
    return outs


def _expand_optional(text: str, keep: bool) -> str:
    """A syntax summary's ``[optional]`` parts dropped (keep=False) or written out."""
    return re.sub(r"\[([^\]]*)\]", (lambda m: m.group(1)) if keep else "", text)


@pytest.mark.parametrize("block", BLOCKS, ids=[b.id for b in BLOCKS])
def test_readme_block_runs(block, tmp_path, monkeypatch):
    _prepare(block, tmp_path)
    monkeypatch.chdir(tmp_path)
    if block.kind == "python":
        scope: dict = {"__name__": "__main__"}   # as `python block.py` runs it
        exec(compile(block.text, f"README.md:{block.line}", "exec"), scope)
        for heading, check in CHECKS.items():
            if block.section.startswith(heading):
                check(tmp_path)
        return
    if block.kind == "surf":
        import surfels

        if "[" in block.text:  # a syntax summary: run it on a sheet, both ways
            for keep in (False, True):
                s = surfels.Session()
                s.run_string("DEFAULT s=1\nHIGHLIGHT 0 0 0 SIZE = 3\n"
                             + _expand_optional(block.text, keep), file="README.md")
                assert s.system.n > 50
            return
        (tmp_path / "sphere.surf").write_text(block.text + "\n")   # as the README says
        _run_cli(["run", "sphere.surf"], tmp_path)
        return
    if CLUSTER in block.text:
        distributed = pytest.importorskip("distributed", reason="surfels[batch] not installed")
        with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                      dashboard_address=None) as cluster:
            address = cluster.scheduler_address
            block = Block(block.section, block.kind, block.line,
                          block.text.replace(CLUSTER, address))
            ran = _run_shell(block, tmp_path, cluster=True)
        assert ran and all(address in args for args in ran)     # every surfels line ran
        assert (tmp_path / "jobs" / "mesh" / "ball.obj").is_file()        # the batch ran its jobs
    else:
        ran = _run_shell(block, tmp_path)
    for args in ran:
        for out in _outputs(args):
            path = tmp_path / out
            assert path.exists() and (path.is_dir() or path.stat().st_size > 0), out


def test_every_block_is_found():
    kinds = [b.kind for b in BLOCKS]
    assert kinds.count("python") >= 6 and kinds.count("surf") >= 2 and kinds.count("shell") >= 4
    sections = {b.section for b in BLOCKS}
    for heading in ("## Set up and run", "## Python in a minute", "## Morphing",
                    "## Many jobs and clusters"):
        assert any(s.startswith(heading) for s in sections), heading
    assert any(CLUSTER in b.text for b in BLOCKS)               # the cluster block too
    # every fenced block but those of the Architecture section (the layers and the package
    # map), and every indented surfels line, is run
    lines = README.read_text().splitlines()
    fences = sum(1 for ln in lines if ln.startswith("```")) // 2
    start = lines.index("## Architecture")
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
    skipped = sum(1 for ln in lines[start:end] if ln.startswith("```")) // 2
    assert skipped == 2
    fenced = [b for b in BLOCKS if lines[b.line - 2].startswith("```")]
    assert len(fenced) == fences - skipped, (len(fenced), fences)
    indented = [ln[4:] for ln in lines if ln.startswith("    surfels ")]
    assert all(any(ln in b.text for b in BLOCKS) for ln in indented), indented


def test_parser_finds_fenced_and_indented_blocks():
    text = ("# T\n## A (x)\n```python\nprint(1)\n```\n\nsome words:\n\n    surfels info a.ply\n"
            "    surfels info b.ply\n\n## Package map\n```\nsurfels/\n```\n```sh\nsurfels bench\n```\n")
    blocks = readme_blocks(text)
    assert [(b.kind, b.line, b.text) for b in blocks] == [
        ("python", 4, "print(1)"), ("shell", 9, "surfels info a.ply\nsurfels info b.ply")]
    assert blocks[0].id == "A:4:python"
    assert _expand_optional("CUT 1 [UP 0 0 1] [GAP 1]", keep=True) == "CUT 1 UP 0 0 1 GAP 1"
    assert _expand_optional("CUT 1 [UP 0 0 1] [GAP 1]", keep=False) == "CUT 1  "
