"""The MESH script command and the LOAD readers of mesh and point files: a mesh, point
set or volume file sampled into particles (``surfels.sampling.sample_file``)."""

from __future__ import annotations

from pathlib import Path

from ...errors import ValidationError
from ...io.formats import suffixes
from ...sampling import load_mesh_file, sample_file
from ...validate import hetero_threshold, particle_size


MESH_OPTIONS = ("s", "size", "hetero", "iterations")


def mesh_args(command) -> tuple[Path, float | None, int, float | None]:
    """The arguments of ``MESH "file" [s=<size>] [<iterations>] [hetero=<t>]``, checked
    without a session (MESH's parse-time check; the file is read when it runs).

    Returns:
        (the file, resolved against the script's folder; size or None; settling
        iterations, default 10; the heterogeneous threshold or None).

    Raises:
        ScriptError: no file or two, a second number, an unknown option, a value that is
            not a number, size <= 0, threshold < 0, iterations not a whole number >= 0.
    """
    a = command.args
    pos = list(a.get("positional", []))
    opts = {str(k).lower(): v for k, v in a.get("options", {}).items()}
    files = [p for p in pos if isinstance(p, str)]
    if len(files) != 1:
        raise command.error('MESH needs one file name in double quotes: MESH "file.obj" s=1')
    nums = [p for p in pos if not isinstance(p, str)]
    for key in opts:
        if key not in MESH_OPTIONS:
            raise command.error_at(key, f"MESH: unknown option {key}=; known: s, hetero, "
                                        "iterations")
    for key, v in opts.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise command.error_at(key, f"MESH: {key}= takes a number, got {v!r}")
    if "iterations" in opts:
        nums.append(opts["iterations"])
    if len(nums) > 1 or (nums and (int(nums[0]) != nums[0] or nums[0] < 0)):
        raise command.error("MESH takes at most one whole number >= 0: the settling "
                            "iterations")
    size = opts.get("s", opts.get("size"))
    hetero = opts.get("hetero")
    for key, value, check in (("s" if "s" in opts else "size", size, particle_size),
                              ("hetero", hetero, hetero_threshold)):
        if value is not None:
            try:
                check(value)
            except ValidationError as exc:
                raise command.error_at(key, f"MESH: {exc}") from None
    path = Path(files[0]).expanduser()
    path = path if path.is_absolute() else Path(command.base_dir) / path
    return (path, None if size is None else float(size), int(nums[0]) if nums else 10,
            None if hetero is None else float(hetero))


def mesh_command(session, command) -> None:
    """Script handler of the extension ``MESH "file" [s=<size>] [<iterations>] [hetero=<t>]``.

    Samples a mesh (or point set, or volume) file and adds the particles to the focused
    system. Defaults: s=1, 10 settling iterations, homogeneous.
    """
    path, size, iterations, hetero = mesh_args(command)
    system = sample_file(path, size=size, hetero=hetero, iterations=iterations)
    session.add_particles(system)


def register_script_commands() -> None:
    """Register MESH and the LOAD readers of mesh files with the script interpreter."""
    from ...session import register_loader
    from ..commands import register_command

    register_command("MESH", mesh_command, check=mesh_args,
                     help='MESH "file" [s=<size>] [<iterations>] [hetero=<threshold>]: sample '
                          "a mesh, point set or volume into the focused system")
    for suffix in suffixes(reads="mesh", but=(".ply",)) + suffixes(reads="points", but=(".ply",)):
        register_loader(suffix, load_mesh_file)
    register_loader(".ply", _load_ply)


def _load_ply(path):
    """LOAD of a PLY: a particle file as it is, a PLY with faces sampled like an OBJ."""
    from ...io import load
    from ...io.meshes import ply_has_faces

    return load_mesh_file(path) if ply_has_faces(path) else load(path)
