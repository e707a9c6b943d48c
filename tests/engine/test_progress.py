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
