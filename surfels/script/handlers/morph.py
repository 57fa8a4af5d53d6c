"""Script commands of the morph (thesis Appendix A 3, 4a-4e, 9a-b, 12a-b).

Handlers ``handler(session, command)`` named in ``surfels.script.commands.PLUGINS``
(the application layer: the morph itself, ``surfels.morph``, knows no session).
The morph state lives on the session as fields of its ``SceneState`` this module fills:
``session.morph_seeds`` (list of Seed from CORRESPOND SEED) and ``session.morph_run``
(a ``MorphRun``: the current Morph with the numbers of its source and destination
systems).

- The source is the focused system; the destination is ``CORRESPOND TARGET k`` or, when
  there are exactly two systems, the other one.
- CORRESPOND MOPS_MACRO runs the macro morph only, MOPS_MICRO the micro morph only,
  MOPS_BOTH (and the default MOPS_OFF, the thesis' default UI mode) both.
- CORRESPOND PARAMETERS MOPS_MACRO EIGEN | RIGID picks the alignment; RIGID uses the
  particles of the first CORRESPOND SEED as the chosen pair (§4.1.1).
- INTERPOLATION GROW MOPS_ON | MOPS_OFF turns particle birth (§4.2.5) on or off.
- CORRESPOND EPS e (``session.morph_epsilon``) is the eps of §4.2.4: a new morph starts
  with it, a morph in progress takes it at its next MORPH (its eps schedule then grows
  from e, up to max(eps_max, e)).
- MORPH n runs n more iterations of the current morph (creating it if needed) and puts
  the frame in the focused system; MORPH "base" n runs it to completion, writing
  ``base_0000.ply`` (the start), one frame every n iterations, the final one last.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from ...errors import ValidationError
from ...system import R11, ParticleSystem
from ...morph.correspond import Seed
from ...morph.morpher import Morph
from ...morph.params import MorphParams
from ...session.state import MorphRun


def _pair(session) -> tuple[int, int]:
    """(source, destination): ``Session.morph_systems`` (the rule, written once)."""
    return session.morph_systems()


def _options(session) -> dict:
    mode = str(getattr(session.morph_mode, "value", session.morph_mode)).upper()
    sub = str(getattr(session.macro_submode, "value", session.macro_submode)).upper()
    opts = {"birth": bool(session.grow), "adopt_after": 100 if session.grow else 0}
    if mode == "MOPS_MACRO":
        opts["micro"] = False
    if mode == "MOPS_MICRO":
        opts["macro"] = "none"
    else:
        opts["macro"] = "rigid" if sub == "RIGID" else "eigen"
    return opts


def _eps_options(session) -> dict:
    """epsilon (CORRESPOND EPS) and an eps_max the schedule can start from."""
    eps = float(session.morph_epsilon)
    return {"epsilon": eps, "eps_max": max(MorphParams.eps_max, eps)}


def _build(session) -> Morph:
    src, dst = _pair(session)
    seeds = list(session.morph_seeds) or None
    opts = {**_options(session), **_eps_options(session)}
    macro_particles = None
    if opts.get("macro") == "rigid":
        if not seeds:
            raise ValidationError("RIGID macro alignment needs a chosen particle in each system: "
                                  "give one with CORRESPOND SEED i j")
        macro_particles = (seeds[0].source, seeds[0].destination)
    m = Morph(session.systems[src], session.systems[dst], physics=session.params, seeds=seeds,
              macro_particles=macro_particles, **opts)
    session.morph_run = MorphRun(m, src, dst, session.systems[src].version)
    return m


def _current(session) -> Morph:
    run = session.morph_run
    if run is not None:
        m, src = run.morph, run.source
        if ((src, run.destination) == _pair(session)
                and session.systems[src].version == run.source_version):
            eps = _eps_options(session)
            if m.params.epsilon != eps["epsilon"]:  # CORRESPOND EPS since the last MORPH
                m.params = m.params.replace(**eps)
                m.eps = eps["epsilon"]
            return m
    return _build(session)


def _put(target: ParticleSystem, frame: ParticleSystem) -> None:
    """``target`` (the same object) takes the frame's particles, colors, attributes and
    scale: a morph's frames are in the destination's units, as ``surfels morph`` writes
    them (a source of scale 1.6 morphed into a cube of scale 0.028 had kept 1.6 and
    spanned +-30.8 world units where the cube spans +-0.54)."""
    target.assign(frame)
    target.scale = frame.scale


def _show(session, m: Morph, src: int, final: bool = False) -> None:
    """Put the morph's current frame into the source system (the same object); ``final``:
    the morph's own state, as its last written frame."""
    target = session.systems[src]
    _put(target, m.frame(drift=1.0 if final else None))
    session.morph_run = replace(session.morph_run, source_version=target.version)


def compute_correspondence(session, command) -> None:
    """COMPUTE CORRESPONDENCE: (re)build the morph and its correspondence; print a summary."""
    m = _build(session)
    session.echo(f"correspondence ({m.correspondence_mode} map): {m.correspondence.summary()}")


def correspond_seed(session, command) -> None:
    """CORRESPOND SEED i j [SWEEP sx sy sz dx dy dz]: add a seed pair (0-based indices)."""
    a = command.args
    src, dst = _pair(session)
    ns, nd = session.systems[src].n, session.systems[dst].n
    if not 0 <= a["source"] < ns:
        raise command.error(f"source particle {a['source']} out of range 0..{ns - 1}")
    if not 0 <= a["destination"] < nd:
        raise command.error(f"destination particle {a['destination']} out of range 0..{nd - 1}")
    sweep_s = tuple(a["sweep_source"]) if a.get("sweep_source") is not None else (1.0, 0.0, 0.0)
    sweep_d = tuple(a["sweep_destination"]) if a.get("sweep_destination") is not None else None
    seeds = list(session.morph_seeds)
    seeds.append(Seed(int(a["source"]), int(a["destination"]), sweep_s, sweep_d))
    session.morph_seeds = seeds
    session.morph_run = None


def morph(session, command) -> None:
    """MORPH n | MORPH "base" n (thesis 12a-b)."""
    n = int(command.args["iterations"])
    m = _current(session)
    src = session.morph_run.source
    if command.args.get("file") is None:
        with session.progress("morph", n) as bar:
            for k in range(n):
                m.step(1)
                bar.update(k + 1)
        _show(session, m, src)
        r = m.record
        resid = r.residual_mean[-1] / R11 if r.residual_mean else float("nan")
        session.echo(f"morph: {n} iterations (iteration {m.iteration}), {m.system.n} particles, "
                     f"residual {resid:.3f} r(1,1), eps {m.eps:.3g}"
                     f"{', converged' if m.converged else ''}")
        return
    base = command.path()
    out_dir, stem = base.parent, base.name
    if stem.lower().endswith(".ply"):
        stem = stem[:-4]
    if out_dir.exists() and not out_dir.is_dir():
        raise command.error(f"{out_dir} exists and is not a folder")
    out_dir.mkdir(parents=True, exist_ok=True)   # Morph.run creates it too; say it here
    total = m.params.max_iterations
    with session.progress("morph", total) as bar:
        res = m.run(every=n, out_dir=out_dir, base=stem, callback=lambda k, _m: bar.update(k),
                    final_name=None)
    _show(session, m, src, final=True)
    session.echo(f"morph: {res.summary()}; wrote {len(res.frames)} frames {stem}_0000.ply ..")


def visualize(session, command) -> None:
    """VISUALIZE "base": load the cached frames base_NNNN.ply (the last one is shown) and
    turn them into ``base.mp4`` through one camera fitted to every frame."""
    from ...io import load
    from ...render.animate import visualize as to_video

    base = command.path()
    stem = base.name[:-4] if base.name.lower().endswith(".ply") else base.name
    files = sorted(Path(base.parent).glob(f"{stem}_[0-9][0-9][0-9][0-9].ply"))
    if not files:
        raise command.error(f"no frames {stem}_NNNN.ply in {base.parent}")
    frames = [load(f) for f in files]
    session.morph_frames = frames
    _put(session.system, frames[-1])
    video = to_video(base.parent / stem)
    session.echo(f"visualize: {len(frames)} frames of {stem} -> {video}")


__all__ = ["compute_correspondence", "correspond_seed", "morph", "visualize", "np"]
