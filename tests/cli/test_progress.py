"""The progress bars show the displacement limiter's count while it is not zero (issue 17)."""

import surfels as sf
from surfels.cli.progress import limiter_note, stage_bars


def squeezed_pair():
    return sf.ParticleSystem([[0, 0, 0], [0.5 * sf.R11, 0, 0]], [[0, 0, 1]] * 2)


def test_limiter_note_is_empty_at_zero():
    assert limiter_note(0) == ""
    assert limiter_note(1) == "limiter: 1 particle-step held back"
    assert limiter_note(12345) == "limiter: 12,345 particle-steps held back"


def test_a_bar_shows_the_particle_steps_held_back_during_its_stage(capsys):
    with stage_bars(quiet=False, transient=False) as update:
        update("calm", "calm", 0, 1)
        sf.Simulation(sf.plane(4, 4)).step(5)           # nothing squeezed
        update("calm", "calm", 1, 1)
        update("squeeze", "squeeze", 0, 1)
        sf.Simulation(squeezed_pair()).step(1)           # both particles held back
        update("squeeze", "squeeze", 1, 1)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    calm = [line for line in lines if line.startswith("calm")]
    squeeze = [line for line in lines if line.startswith("squeeze")]
    assert calm and "limiter" not in calm[-1]
    assert squeeze and "limiter: 2 particle-steps held back" in squeeze[-1]
