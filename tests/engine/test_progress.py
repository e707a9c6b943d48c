"""Progress bars redraw sparsely off a terminal (a log file must not fill with carriage returns)."""

import io

from spherofuse.progress import LOG_INTERVAL, progress_bar


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_a_bar_written_to_a_file_redraws_at_most_every_log_interval():
    log = io.StringIO()
    bar = progress_bar(range(1000), file=log, desc="run")
    assert bar.mininterval == LOG_INTERVAL
    for _ in bar:
        pass
    bar.close()
    assert log.getvalue().count("\r") <= 3  # the first draw and the last, not one per item


def test_a_bar_on_a_terminal_keeps_tqdms_redraw_rate():
    bar = progress_bar(range(3), file=_Terminal(), desc="run")
    assert bar.mininterval == 0.1
    bar.close()


def test_a_run_logged_to_a_file_does_not_redraw_its_bar_every_frame(tmp_path, capsys):
    # make demo > log: the bar's postfix (time, speed) must not force a redraw per frame
    from spherofuse.scenario import Scenario
    from spherofuse.simulation import Simulation

    sc = Scenario.default().with_overrides({"spheroids.0.particles": 30, "spheroids.1.particles": 30,
                                            "solver.frames": 200, "solver.steps_per_frame": 1})
    capsys.readouterr()
    Simulation(sc).run(tmp_path / "run", progress=True)
    err = capsys.readouterr().err  # pytest's capture is not a terminal
    assert err.count("\r") <= 5, err[-500:]
