# Train on the whole training cohort (less the validation part); test on the other cohort.
# The subsets are seeded by `seed` here, not by the run's seed, so the validation scans
# stay the same across training seeds and the n200 > n100 > n50 subsets are nested.
n_train: null        # training scans drawn from the cohort after validation is held out; null = all
val_fraction: 0.1    # share of the training cohort held out for validation (at least 1 scan if > 0)
seed: 0
