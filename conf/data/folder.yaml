# A user's data in the original layout: data.source.root=ROOT (run semkp.preprocess first).
# Cohorts: ROOT/<train> and ROOT/<test> (each with preprocessed_data/*.npz, or the npz
# files directly); with test: null the training folder is split at random instead.
defaults:
  - _base
  - _self_

source:
  kind: folder
  root: ???
  train: train          # subfolder of ROOT with the training cohort; null = ROOT itself
  test: test            # subfolder with the test cohort; null = random split of the training folder
  test_fraction: 0.2    # used when test is null
