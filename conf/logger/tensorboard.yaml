# semkp's subclasses of Lightning's loggers (semkp/loggers.py): same files, but a resumed
# run keeps its earlier CSV rows and every logged value reaches disk at once.
tensorboard:
  _target_: semkp.loggers.TensorBoardLogger
  save_dir: ${paths.output_dir}/tensorboard
  name: null
  version: ""
  default_hp_metric: false
csv:
  _target_: semkp.loggers.CSVLogger
  save_dir: ${paths.output_dir}
  name: csv
  version: ""
