# The run's log: every line (the result, resume and interrupt lines, pre-training's progress) goes
# to <run dir>/lifelong.log; the terminal shows warnings and errors only, printed through the
# progress bar, and the command's own lines (which it prints itself).
version: 1
formatters:
  simple:
    format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
  plain:
    format: '%(levelname)s: %(message)s'
handlers:
  console:
    class: llirl.commandline.ProgressBarHandler
    formatter: plain
    level: WARNING
  file:
    class: logging.FileHandler
    formatter: simple
    filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
root:
  level: INFO
  handlers: [console, file]
disable_existing_loggers: false
