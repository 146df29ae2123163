"""Experiments on top of the task files and the simulation: the paper's reproduction
(:mod:`~mpic.experiments.reproduce`, :mod:`~mpic.experiments.figures`), the identification of the
realised impedance (:mod:`~mpic.experiments.identify`), benchmarks (:mod:`~mpic.experiments.bench`),
fuzz campaigns (:mod:`~mpic.experiments.fuzz`, :mod:`~mpic.experiments.fuzz_arm`) and parameter
sweeps (:mod:`~mpic.experiments.sweep`)."""
