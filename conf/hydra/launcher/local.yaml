# Hydra's basic launcher, the default: the jobs of a sweep one after the other in this
# process, each in its own directory hydra.sweep.dir/<job number>. `hydra/launcher=basic`
# is the same launcher (this file is not named basic.yaml: it would shadow Hydra's own
# config and trigger its schema-matching warning).
#   python -m semkp.train experiment=sampling_study preset=cpu_sweep
_target_: hydra._internal.core_plugins.basic_launcher.BasicLauncher
