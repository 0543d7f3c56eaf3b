"""torchrl's CSV logger with a header row in every scalar file.

torchrl's :class:`~torchrl.record.loggers.CSVLogger` writes bare ``step,value`` rows, which
pandas, spreadsheets and ``csv.DictReader`` read as data from the first row on. This logger is
the same logger with ``step,value`` written first into each new file (a resumed run appends to
its files and writes no second header).
"""

from __future__ import annotations

import os

from torchrl.record.loggers.csv import CSVExperiment, CSVLogger

#: The first row of every scalar file.
CSV_HEADER = "step,value"


class _HeaderCSVExperiment(CSVExperiment):
    def add_scalar(self, name: str, value: float, global_step: int | None = None) -> None:
        path = os.path.join(self.log_dir, "scalars", f"{name}.csv")
        if path not in self.files and (not os.path.isfile(path) or os.path.getsize(path) == 0):
            os.makedirs(os.path.dirname(path), exist_ok=True)
            self.files[path] = open(path, "a+")  # noqa: SIM115  (kept open, as torchrl's are)
            self.files[path].write(CSV_HEADER + "\n")
        super().add_scalar(name, value, global_step)


class HeaderCSVLogger(CSVLogger):
    """:class:`~torchrl.record.loggers.CSVLogger` whose scalar files start with ``step,value``."""

    def _create_experiment(self) -> CSVExperiment:
        return _HeaderCSVExperiment(
            os.path.join(self.log_dir, self.exp_name),
            video_format=self.video_format,
            video_fps=self.video_fps,
        )
