"""Script extension ``RENDER "file.png" [size="WxH"] [color=ATTR] [supersample=N]
[projection=orthographic] [mesh=on] [mesh_mode=both] [disc_scale=X]``: a picture of every
system of the session through the session's camera (the one CAMERA RESET resets).

A camera that was never fitted to a scene is not moved: the picture uses a copy of
it aimed at the systems, so the first RENDER frames what is there.
"""

from __future__ import annotations

import os
from pathlib import Path

from ...errors import ValidationError

RENDER_HELP = ('RENDER "file.png" [size="WxH"] [color=system|size|selection|active|curvature|'
               'normal] [supersample=N] [projection=perspective|orthographic] [mesh=on] '
               '[mesh_mode=shaded|wireframe|both] [disc_scale=X]')
"""Usage line of the RENDER command."""

_OPTIONS = ("size", "color", "supersample", "projection", "mesh", "mesh_mode", "disc_scale")


def render_args(command) -> tuple[Path, dict]:
    """RENDER's arguments, checked without a session (its parse-time check).

    Returns:
        (the .png file, resolved against the script's folder; the options by name, with
        ``size`` as (width, height) and ``mesh`` as a bool).

    Raises:
        ScriptError: not one file name, an unknown option, a file that is not a .png,
            a malformed size, a supersample that is not a whole number >= 1, an unknown
            projection or mesh_mode, mesh not on or off, a disc_scale that is not a
            number > 0.
    """
    from ...render.frame import parse_size

    args = command.args
    pos, opts = args.get("positional", []), dict(args.get("options", {}))
    if len(pos) != 1 or not isinstance(pos[0], str):
        raise command.error(f"expected {RENDER_HELP}")
    for key in opts:
        if key not in _OPTIONS:
            raise command.error_at(key, f"RENDER: unknown option {key!r}; known: "
                                        f"{', '.join(_OPTIONS)}")
    p = Path(pos[0]).expanduser()
    out = Path(os.path.abspath(p if p.is_absolute() else Path(command.base_dir) / p))
    if out.suffix.lower() != ".png":
        raise command.error(f"RENDER writes a .png, got {out.name!r} (animations: "
                            "surfels render or VISUALIZE)")
    try:
        opts["size"] = parse_size(str(opts.get("size", "800x600")))
    except ValidationError as exc:
        raise command.error_at("size", f"RENDER: {exc}") from None
    mesh = str(opts.get("mesh", "off")).lower()
    if mesh not in ("on", "off", "1", "0", "true", "false", "yes", "no"):
        raise command.error_at("mesh", f"RENDER: mesh must be on or off, got {mesh!r}")
    opts["mesh"] = mesh in ("on", "1", "true", "yes")
    choices = {"projection": ("perspective", "orthographic"),
               "mesh_mode": ("shaded", "wireframe", "both")}
    for key, allowed in choices.items():
        if key in opts:
            opts[key] = str(opts[key]).lower()
            if opts[key] not in allowed:
                raise command.error_at(key, f"RENDER: {key} must be one of "
                                            f"{', '.join(allowed)}, got {opts[key]!r}")
    v = opts.get("supersample", 1)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or v != int(v) or v < 1:
        raise command.error_at("supersample", f"RENDER: supersample must be a whole number "
                                              f">= 1, got {v!r}")
    if "supersample" in opts:
        opts["supersample"] = int(v)
    v = opts.get("disc_scale", 1.0)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
        raise command.error_at("disc_scale", f"RENDER: disc_scale must be a number > 0, "
                                             f"got {v!r}")
    return out, opts


def render_command(session, command) -> None:
    """Handler of ``RENDER`` (see module docstring): writes one PNG, atomically."""
    from ...render.animate import write_png
    from ...render.frame import as_systems, render_buffers, scene_points

    out, opts = render_args(command)
    size, mesh_on = opts.pop("size"), opts.pop("mesh")
    try:
        kw = {k: opts[k] for k in ("color", "supersample", "mesh_mode", "disc_scale") if k in opts}
        systems = [session.systems[k] for k in sorted(session.systems)]
        meshes = None
        if mesh_on:
            from ...mesh import triangulate
            from ...tools.knife import cut_sides

            meshes = [triangulate(s, apart=cut_sides(s)) for s in systems if s.n >= 3]
            kw["particles"] = False
        cam = session.camera
        projection = opts.get("projection")
        if cam._fitted is None or projection is not None:
            cam = cam.copy()
            if projection is not None:
                cam.projection = projection
                cam.__post_init__()
            pts, rad = scene_points(as_systems(systems), meshes or [], kw.get("disc_scale", 1.0))
            cam.fit(pts, rad, aspect=size[0] / size[1])
        res = render_buffers(systems, cam, size, mesh=meshes, **kw)
        write_png(res.image, out)
    except ValidationError as exc:
        if "color" in kw and "color" in str(exc):   # (an attribute only the session knows)
            raise command.error_at("color", f"RENDER: {exc}") from exc
        raise command.error(f"RENDER: {exc}") from exc
    session.echo(f"render: wrote {out} ({size[0]}x{size[1]})")


def register_script_commands() -> None:
    """Register RENDER, with its parse-time check."""
    from ..commands import register_command

    register_command("RENDER", render_command, check=render_args,
                     help=RENDER_HELP + ": a PNG picture of every system through the session's "
                                        "camera")
