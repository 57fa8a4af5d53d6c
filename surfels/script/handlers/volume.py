"""The VOLUME script command (thesis Appendix A 21): sample a volume file into the
focused system (``surfels.volume.sample_volume``)."""

from __future__ import annotations

from ...volume import sample_volume


def _session_progress(session, total: int):
    """A progress(stage, done, total) callback over a session's progress bar."""
    bar = session.progress("VOLUME", total)
    state = {"base": 0, "stage": None, "last": 0}

    def progress(stage, done, n):
        if not stage.startswith("settle"):
            return
        if stage != state["stage"]:
            state["base"] += state["last"]
            state["stage"], state["last"] = stage, 0
        state["last"] = done
        bar.update(min(total, state["base"] + done))

    return bar, progress


def volume_command(session, command) -> None:
    """Script handler of ``VOLUME "file" s=<size> <0|1> <threshold> <iterations>`` (App. A 21).

    Samples the file (homogeneous for 0, heterogeneous with the normal std-dev
    ``threshold`` for 1), settles ``iterations`` steps, and adds the particles to the
    focused system (``Session.add_particles``).
    """
    a = command.args
    hetero = float(a["threshold"]) if a["heterogeneous"] else None
    iterations = int(a["iterations"])
    bar, progress = _session_progress(session, iterations * (2 if hetero else 1))
    with bar:
        system = sample_volume(command.path(), size=float(a["size"]), hetero=hetero,
                               iterations=iterations, progress=progress)
    session.add_particles(system)
