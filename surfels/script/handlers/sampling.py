"""The MESH script command and the LOAD readers of mesh and point files: a mesh, point
set or volume file sampled into particles (``surfels.sampling.sample_file``)."""

from __future__ import annotations

from pathlib import Path

from ...sampling import load_mesh_file, sample_file


def mesh_command(session, command) -> None:
    """Script handler of the extension ``MESH "file" [s=<size>] [<iterations>] [hetero=<t>]``.

    Samples a mesh (or point set, or volume) file and adds the particles to the focused
    system. Defaults: s=1, 10 settling iterations, homogeneous.
    """

    a = command.args
    pos = list(a.get("positional", []))
    opts = {str(k).lower(): v for k, v in a.get("options", {}).items()}
    files = [p for p in pos if isinstance(p, str)]
    if len(files) != 1:
        raise command.error('MESH needs one file name in double quotes: MESH "file.obj" s=1')
    nums = [p for p in pos if not isinstance(p, str)]
    if len(nums) > 1 or (nums and (isinstance(nums[0], bool) or int(nums[0]) != nums[0]
                                   or nums[0] < 0)):
        raise command.error("MESH takes at most one whole number: the settling iterations")
    unknown = set(opts) - {"s", "size", "hetero", "iterations"}
    if unknown:
        raise command.error(f"MESH: unknown option(s) {', '.join(sorted(unknown))}; "
                            "known: s, hetero, iterations")
    size = opts.get("s", opts.get("size"))
    iterations = int(opts.get("iterations", nums[0] if nums else 10))
    hetero = opts.get("hetero")
    path = Path(command.base_dir) / files[0] if not Path(files[0]).is_absolute() \
        else Path(files[0])
    system = sample_file(path, size=None if size is None else float(size),
                         hetero=None if hetero is None else float(hetero),
                         iterations=iterations)
    session.add_particles(system)


def register_script_commands() -> None:
    """Register MESH and the LOAD readers of mesh files with the script interpreter."""
    from ...session import register_loader
    from ..commands import register_command

    register_command("MESH", mesh_command,
                     help='MESH "file" [s=<size>] [<iterations>] [hetero=<threshold>]: sample '
                          "a mesh, point set or volume into the focused system")
    for suffix in (".obj", ".stl", ".off", ".xyz"):
        register_loader(suffix, load_mesh_file)
