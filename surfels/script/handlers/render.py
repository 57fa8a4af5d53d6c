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


def render_command(session, command) -> None:
    """Handler of ``RENDER`` (see module docstring): writes one PNG, atomically."""
    from ...render.animate import write_png
    from ...render.frame import as_systems, parse_size, render_buffers, scene_points

    args = command.args
    pos, opts = args.get("positional", []), dict(args.get("options", {}))
    if len(pos) != 1 or not isinstance(pos[0], str):
        raise command.error(f"expected {RENDER_HELP}")
    unknown = sorted(set(opts) - set(_OPTIONS))
    if unknown:
        raise command.error(f"RENDER: unknown option {unknown[0]!r}; known: {', '.join(_OPTIONS)}")
    p = Path(pos[0]).expanduser()
    out = Path(os.path.abspath(p if p.is_absolute() else Path(command.base_dir) / p))
    if out.suffix.lower() != ".png":
        raise command.error(f"RENDER writes a .png, got {out.name!r} (animations: "
                            "surfels render or VISUALIZE)")
    try:
        size = parse_size(str(opts.pop("size", "800x600")))
        mesh_on = str(opts.pop("mesh", "off")).lower() in ("on", "1", "true", "yes")
        kw = {k: opts[k] for k in ("color", "supersample", "mesh_mode", "disc_scale") if k in opts}
        if "supersample" in kw and kw["supersample"] != int(kw["supersample"]):
            raise ValidationError(f"supersample must be a whole number, got {kw['supersample']}")
        systems = [session.systems[k] for k in sorted(session.systems)]
        meshes = None
        if mesh_on:
            from ...mesh import triangulate

            meshes = [triangulate(s) for s in systems if s.n >= 3]
            kw["particles"] = False
        cam = session.camera
        projection = opts.get("projection")
        if cam._fitted is None or projection is not None:
            cam = cam.copy()
            if projection is not None:
                cam.projection = str(projection).lower()
                cam.__post_init__()
            pts, rad = scene_points(as_systems(systems), [], kw.get("disc_scale", 1.0))
            if meshes:
                import numpy as np

                pts = np.concatenate([pts] + [m.vertices for m in meshes])
                rad = np.concatenate([rad, np.zeros(len(pts) - len(rad))])
            cam.fit(pts, rad, aspect=size[0] / size[1])
        res = render_buffers(systems, cam, size, mesh=meshes, **kw)
        write_png(res.image, out)
    except ValidationError as exc:
        raise command.error(f"RENDER: {exc}") from exc
    session.echo(f"render: wrote {out} ({size[0]}x{size[1]})")
